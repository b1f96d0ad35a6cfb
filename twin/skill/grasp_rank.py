"""Rank pinch candidates by what the fingers would do to the pile (pure functions on boxes).

For every candidate of `twin.skill.grasp` the three fingers (boxes read off the gripper model at the
candidate's opening, `twin.robot.pinch_model`, grown by ``clearance``) and the palm are placed at the
pinch pose and tested against the neighbours' boxes (`twin.geometry.obb`, batched):

* a finger that meets a neighbour it can push aside — the neighbour carries nothing (no box
  rests on it), leans by more than ``yield_tilt`` (35°, beyond the friction angle atan 0.6 =
  31°: it has no flattish top, so a finger slides down its faces and shoves it; on a flat top
  it would land), and the overlap is at most ``max_push`` — *yields*: the candidate keeps its
  depth and the overlap (m) is a displacement cost, the neighbour is named in ``Grasp.pushes``;
* any other overlap *lands*: the finger would stop on that neighbour, so the pose retreats
  along the approach until every landing finger is clear (`twin.geometry.obb.retreat`); the same holds
  for the table and, when a point cloud is given, for the obstacle points inside a finger
  (the third-deepest point counts, so a few stray points do not decide). A candidate whose
  pad depth after the retreat is below ``min_depth``, or whose pad no longer lies on the face,
  is infeasible (``blocked``);
* an object that carries another (a box rests on it, `resting`) is not lifted at all
  (``covered``), and a neighbour between the fingers above the object or in the palm
  (``covered``, ``palm``) makes the candidate infeasible;
* at the retreated pose the fingers are checked once more, swept back along the approach over
  the last ``descent`` m (the guarded descent's path): any contact there that would not yield
  makes the candidate ``blocked``.

Feasible candidates are ordered by the cost (dimensionless, lower first)

    w_push·Σ pushes/1 cm + w_depth·(d_max − d)/d_max + w_tilt·tilt/tilt_max + w_shift·|shift|/shift_max
    + w_clear·(1 − min(gap, 1 cm)/1 cm) + w_yaw·|Δψ|/π + w_width·width/width_max + w_tight·[tight],

where ``gap`` is the smallest distance (lower bound) from a finger to an untouched neighbour and
``Δψ`` the wrist rotation from the current TCP yaw; ``[tight]`` is 1 for the narrow pre-opening.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from twin.geometry.box import Box
from twin.geometry.obb import OBB, box_obb, column, penetration, retreat, stack
from twin.robot.pinch_model import PinchVolumes, volumes_for_gap
from twin.skill.grasp import Grasp, GraspParams, cuboid_candidates
from twin.skill.grasp_shapes import shape_candidates

NEAR = 0.22  # m, neighbours farther than this from the object are not considered
CLEAR_CAP = 0.01  # m


@dataclass(frozen=True)
class RankWeights:
    push: float = 1.0
    depth: float = 0.5
    tilt: float = 0.4
    shift: float = 0.15
    clearance: float = 0.3
    yaw: float = 0.05
    width: float = 0.2
    tight: float = 0.3  # a narrow pre-opening leaves less room for error in the box estimate


def resting(boxes: list[Box]) -> np.ndarray:
    """(N, N) bool: ``[i, j]`` when box j lies higher than box i and reaches into the column over
    the central 90 % of i's footprint (`column`)."""
    if not boxes:
        return np.zeros((0, 0), bool)
    obbs = [box_obb(b) for b in boxes]
    pen = penetration(stack([column(o) for o in obbs]), stack(obbs))
    z = np.array([b.pos[2] for b in boxes])
    above = (pen > 0.0) & (z[None, :] > z[:, None] + 0.01)
    np.fill_diagonal(above, False)
    return above


def loads(boxes: list[Box]) -> np.ndarray:
    """For each box, how many of the others rest on it."""
    return resting(boxes).sum(axis=1) if boxes else np.zeros(0, int)


def _world(local: OBB, T: np.ndarray, grow: float = 0.0) -> OBB:
    return OBB(T[:3, :3] @ local.centre + T[:3, 3], T[:3, :3], local.half + grow)


def _between(vol: PinchVolumes, depth: float, clearance: float) -> OBB | None:
    """The space between the fingers above the object (TCP frame), from its top to the knuckles."""
    lo, hi = vol.knuckle_z, -(depth + clearance)
    if hi <= lo:
        return None
    y = float(max(f.centre[1] + f.half[1] for f in vol.fingers))
    return OBB(np.array([0.0, 0.0, 0.5 * (lo + hi)]), np.eye(3),
               np.array([0.5 * vol.gap - 0.001, y, 0.5 * (hi - lo)]))


def _point_retreat(fingers: list[OBB], pts: np.ndarray, keep: int = 3) -> np.ndarray:
    """Per finger: how far back along its z the finger must go to clear the ``keep``-th deepest
    obstacle point inside it (0 when fewer points are inside). A KD-tree over the points picks
    those within each finger's circumscribed sphere; only they are tested against the box."""
    out = np.zeros(len(fingers))
    if len(pts) == 0 or not fingers:
        return out
    from scipy.spatial import cKDTree

    tree = cKDTree(pts)
    centres = np.array([f.centre for f in fingers])
    radii = np.array([float(np.linalg.norm(f.half)) for f in fingers])
    for i, (f, idx) in enumerate(zip(fingers, tree.query_ball_point(centres, radii), strict=True)):
        if len(idx) < keep:
            continue
        local = (pts[idx] - f.centre) @ f.R
        inside = np.all(np.abs(local) <= f.half, axis=1)
        if inside.sum() >= keep:
            out[i] = np.sort(f.half[2] - local[inside, 2])[-keep]
    return out


def rank_grasps(box: Box, others: list[Box], params: GraspParams | None = None, ref_yaw: float = 0.0,
                cloud: np.ndarray | None = None, weights: RankWeights | None = None) -> list[Grasp]:
    """All candidates of ``box``, judged against ``others``: feasible ones first, cheapest first."""
    p, w = params or GraspParams(), weights or RankWeights()
    cands = shape_candidates(box, p) if box.points is not None else cuboid_candidates(box, p)
    if not cands:
        return []
    c0 = np.asarray(box.pos, float)
    near = [o for o in others if float(np.linalg.norm(np.asarray(o.pos) - c0)) < NEAR]
    # something rests on it: lifting it would tip that over (meshes: their box is too loose a footprint)
    if near and box.points is None and resting([box, *near])[0].any():
        for g in cands:
            g.feasible, g.reason = False, "covered"
        return cands
    load = loads(near)
    nb = stack([box_obb(o) for o in near])
    pts = [np.asarray(cloud, float).reshape(-1, 3)] if cloud is not None else []
    for o in near:  # neighbours whose shape is known: their surface points are obstacles too
        if o.points is not None:
            pts.append(np.asarray(o.points) @ box_obb(o).R.T + np.asarray(o.pos))
    obstacle_pts = np.vstack(pts) if pts else np.zeros((0, 3))
    if len(obstacle_pts):
        obstacle_pts = obstacle_pts[np.linalg.norm(obstacle_pts[:, :2] - c0[:2], axis=1) < 0.2]
    vols = [volumes_for_gap(min(g.open_gap, 0.1247)) for g in cands]

    # pass 1: at the planned depth, which fingers land and how far back they must go
    fingers = [_world(f, g.T_base_tcp, p.clearance) for g, v in zip(cands, vols, strict=True) for f in v.fingers]
    A = stack(fingers)
    K = len(cands)
    approach = np.repeat(np.array([g.approach for g in cands]), 3, axis=0)
    # a neighbour leaning beyond the friction angle has no flattish top: a finger slides off it
    leaning = np.max(np.abs(nb[1][:, 2, :]), axis=1) < np.cos(p.yield_tilt) if near else np.zeros(0, bool)
    pen = penetration(A, nb)
    yields = (pen > 0) & leaning[None, :] & (load[None, :] == 0) & (pen <= p.max_push)
    lands = (pen > 0) & ~yields
    back = np.where(lands, retreat(A, nb, -approach), 0.0).reshape(K, 3, -1).max(axis=(1, 2), initial=0.0)
    low = A[0][:, 2] - np.sum(np.abs(A[1][:, 2, :]) * (A[2] - p.clearance), axis=1)  # lowest point of each finger
    cos_t = np.maximum(np.array([np.cos(g.tilt) for g in cands]), 0.3)
    table = np.maximum(p.table_z + p.table_clearance - low.reshape(K, 3).min(axis=1), 0.0) / cos_t
    back = np.maximum(back, table)
    if len(obstacle_pts):
        back = np.maximum(back, _point_retreat(fingers, obstacle_pts).reshape(K, 3).max(axis=1))

    # pass 2: at the retreated pose (batched over the candidates)
    for k, (g, v) in enumerate(zip(cands, vols, strict=True)):
        g.retreat = float(back[k])
        g.T_base_tcp = g.T_base_tcp.copy()
        g.T_base_tcp[:3, 3] -= g.retreat * g.approach
        g.depth = float(g.depth - g.retreat)
        g.fingers = tuple(_world(f, g.T_base_tcp, p.clearance) for f in v.fingers)
        if g.retreat > 0 and (g.depth < p.min_depth or (g.shaped and g.retreat > p.clearance)):
            g.feasible, g.reason = False, "blocked"
        elif g.retreat > 0 and not g.shaped and _pad_off(box, g, p):
            g.feasible, g.reason = False, "blocked"
    live = [k for k, g in enumerate(cands) if g.feasible]
    if near and live:
        empty = OBB(np.array([0.0, 0.0, 1e3]), np.eye(3), np.zeros(3))  # for candidates with no gap above
        betw = [_between(vols[k], cands[k].depth, p.clearance) for k in live]
        covered = penetration(stack([_world(b, cands[k].T_base_tcp) if b is not None else empty
                                     for k, b in zip(live, betw, strict=True)]), nb).max(axis=1) > p.clearance
        palm = penetration(stack([_world(vols[k].palm, cands[k].T_base_tcp, p.clearance) for k in live]),
                           nb).max(axis=1) > 0
        # the fingers' sweep over the descent (from `descent` m back along the approach), at the final pose
        swept = [OBB(f.centre - 0.5 * p.descent * cands[k].approach, f.R, f.half + np.array([0, 0, 0.5 * p.descent]))
                 for k in live for f in cands[k].fingers]
        pen2 = penetration(stack(swept), nb).reshape(len(live), 3, -1)
        shove = (pen2 > 0) & leaning[None, None, :] & (load[None, None, :] == 0) & (pen2 <= p.max_push)
        for i, k in enumerate(live):
            g = cands[k]
            if covered[i]:
                g.feasible, g.reason = False, "covered"
            elif palm[i]:
                g.feasible, g.reason = False, "palm"
            elif np.any((pen2[i] > 0) & ~shove[i]):  # a finger would still land somewhere on the way down
                g.feasible, g.reason = False, "blocked"
            else:
                touched = pen2[i].max(axis=0)
                g.pushes = {near[j].name: float(touched[j]) for j in np.flatnonzero(touched > 0)}
                free = pen2[i][pen2[i] <= 0]
                g.clearance = float(min(-free.max(), CLEAR_CAP)) if free.size else CLEAR_CAP
    for g in cands:
        if g.feasible and not near:
            g.clearance = CLEAR_CAP
    out = cands
    d_max = max(p.depths)
    for g in out:
        if g.feasible:
            x = g.T_base_tcp[:3, 0]
            dyaw = abs((np.arctan2(x[1], x[0]) - ref_yaw + np.pi) % (2 * np.pi) - np.pi)
            g.cost = (w.push * sum(g.pushes.values()) / 0.01 + w.depth * (d_max - g.depth) / d_max
                      + w.tilt * g.tilt / p.max_tilt + w.shift * abs(g.shift) / max(max(p.shifts), 1e-9)
                      + w.clearance * (1.0 - g.clearance / CLEAR_CAP) + w.yaw * dyaw / np.pi
                      + w.width * g.width / p.max_width
                      + w.tight * float(g.open_gap - g.width < 2 * p.open_margin - 1e-9))
    return sorted(out, key=lambda g: (not g.feasible, g.cost))


def _pad_off(box: Box, g: Grasp, p: GraspParams) -> bool:
    from twin.geometry.transforms import quat_to_matrix
    from twin.skill.grasp import pad_contact

    half = 0.5 * np.asarray(box.size, float)
    return bool(pad_contact(np.asarray(box.pos, float), quat_to_matrix(box.quat), half, g.axis, g.T_base_tcp,
                            p.pad_half)[0] < p.min_pad_contact)


def plan_grasp(box: Box, others: list[Box], params: GraspParams | None = None, ref_yaw: float = 0.0,
               cloud: np.ndarray | None = None) -> tuple[Grasp | None, str]:
    """The best feasible candidate, or (None, reason): ``too_wide`` (no side or slice fits the
    opening), else the commonest reason among the candidates (``blocked``, ``covered``, ``palm``)."""
    ranked = rank_grasps(box, others, params, ref_yaw, cloud)
    if not ranked:
        return None, "too_wide"
    if ranked[0].feasible:
        return ranked[0], ""
    return None, Counter(g.reason for g in ranked).most_common(1)[0][0]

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
from twin.geometry.point_obstacles import PointObstacles
from twin.robot.pinch_model import PinchVolumes, finger_parts, volumes_for_gap
from twin.robot.sim_gripper import pinch_gap_to_position
from twin.skill.grasp import Grasp, GraspParams, cuboid_candidates
from twin.skill.mesh_grasp import mesh_candidates, replan
from twin.skill.mesh_neighbours import gap as mesh_gap
from twin.skill.mesh_neighbours import hits as mesh_hits
from twin.skill.mesh_neighbours import meet, neighbours
from twin.skill.mesh_support import as_cuboid, resting_on

NEAR = 0.22  # m, neighbours farther than this from the object are not considered
CLEAR_CAP = 0.01  # m
POINT_MARGIN = 0.003  # m finger parts grow by against mesh samples (half their 6 mm spacing)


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
    lever: float = 0.6  # mesh grasps: gravity's arm about the closing axis (the pinch resists little torque)
    contact: float = 0.4  # mesh grasps: share of the pads not on material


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


def _cloud_points(box: Box, cloud: np.ndarray | None, radius: float = 0.2) -> PointObstacles:
    """The cloud's points (perception) within ``radius`` (horizontally) of ``box``: obstacles that
    make landing fingers (one box each) retreat."""
    if cloud is None:
        return PointObstacles(np.zeros((0, 3)))
    pts = np.asarray(cloud, float).reshape(-1, 3)
    return PointObstacles(pts[np.linalg.norm(pts[:, :2] - np.asarray(box.pos, float)[:2], axis=1) < radius])


def rank_grasps(box: Box, others: list[Box], params: GraspParams | None = None, ref_yaw: float = 0.0,
                cloud: np.ndarray | None = None, weights: RankWeights | None = None) -> list[Grasp]:
    """All candidates of ``box``, judged against ``others``: feasible ones first, cheapest first."""
    p, w = params or GraspParams(), weights or RankWeights()
    box = as_cuboid(box)  # a mesh object that is a box (a foam brick) is planned as the cuboid it is
    c0 = np.asarray(box.pos, float)
    near = [as_cuboid(o) for o in others if float(np.linalg.norm(np.asarray(o.pos) - c0)) < NEAR]
    solid = [o for o in near if o.points is None]  # cuboids: tested as boxes
    meshy = [o for o in near if o.points is not None]  # meshes: tested as surface points
    if box.points is not None:  # mesh candidates cost more than the test whether anything rests on it
        if near and resting_on(box, near, bearing=True):  # covered only by what it carries, not by an end
            return [_covered(box)]
        cands = mesh_candidates(box, p)
    else:
        cands = cuboid_candidates(box, p)
    if not cands:
        return []
    # something rests on it: lifting it would tip that over (with meshes: judged on their surfaces)
    if near and box.points is None and (resting([box, *near])[0].any() if not meshy
                                        else resting_on(box, near, bearing=True)):
        for g in cands:
            g.feasible, g.reason = False, "covered"
        return cands
    load = loads(solid)
    nb = stack([box_obb(o) for o in solid])
    landing_pts = _cloud_points(box, cloud)
    ns = neighbours(box, meshy, near) if meshy else []  # mesh neighbours: their surface samples
    vols = [volumes_for_gap(min(g.open_gap, 0.1247)) for g in cands]

    # pass 1: at the planned depth, which fingers land and how far back they must go
    fingers = [_world(f, g.T_base_tcp, p.clearance) for g, v in zip(cands, vols, strict=True) for f in v.fingers]
    A = stack(fingers)
    K = len(cands)
    approach = np.repeat(np.array([g.approach for g in cands]), 3, axis=0)
    # a neighbour leaning beyond the friction angle has no flattish top: a finger slides off it
    leaning = np.max(np.abs(nb[1][:, 2, :]), axis=1) < np.cos(p.yield_tilt) if solid else np.zeros(0, bool)
    pen = penetration(A, nb)
    yields = (pen > 0) & leaning[None, :] & (load[None, :] == 0) & (pen <= p.max_push)
    lands = (pen > 0) & ~yields
    back = np.where(lands, retreat(A, nb, -approach), 0.0).reshape(K, 3, -1).max(axis=(1, 2), initial=0.0)
    low = A[0][:, 2] - np.sum(np.abs(A[1][:, 2, :]) * (A[2] - p.clearance), axis=1)  # lowest point of each finger
    cos_t = np.maximum(np.array([np.cos(g.tilt) for g in cands]), 0.3)
    table = np.maximum(p.table_z + p.table_clearance - low.reshape(K, 3).min(axis=1), 0.0) / cos_t
    back = np.maximum(back, table)
    if len(landing_pts):
        back = np.maximum(back, landing_pts.retreat(fingers).reshape(K, 3).max(axis=1))
    parts = [finger_parts(pinch_gap_to_position(min(g.open_gap, 0.1247))) for g in cands] if ns else []
    if ns:
        n_parts = len(parts[0])
        grow = p.clearance + POINT_MARGIN
        at_depth = [_world(f, g.T_base_tcp, grow) for g, ps in zip(cands, parts, strict=True) for f in ps]
        back = np.maximum(back, meet(ns, at_depth, p.yield_tilt, p.mesh_push)[0].reshape(K, n_parts).max(axis=1))

    # pass 2: at the retreated pose (batched over the candidates)
    for k, (g, v) in enumerate(zip(cands, vols, strict=True)):
        g.retreat = float(back[k])
        g.T_base_tcp = g.T_base_tcp.copy()
        g.T_base_tcp[:3, 3] -= g.retreat * g.approach
        g.depth = float(g.depth - g.retreat)
        g.fingers = tuple(_world(f, g.T_base_tcp, p.clearance) for f in v.fingers)
        if g.shaped and g.retreat > p.clearance:  # a mesh pinch backed off: do its pads still close on material?
            again = replan(box, g.T_base_tcp, p)
            if again is None:
                g.feasible, g.reason = False, "blocked"
            else:
                g.width, g.open_gap, g.contact, g.lever = again.width, again.open_gap, again.contact, again.lever
                g.T_base_tcp, g.depth = again.T_base_tcp, again.depth
                g.fingers = tuple(_world(f, g.T_base_tcp, p.clearance) for f in v.fingers)
        elif g.retreat > 0 and g.depth < p.min_depth and not g.shaped:
            g.feasible, g.reason = False, "blocked"
        elif g.retreat > 0 and not g.shaped and _pad_off(box, g, p):
            g.feasible, g.reason = False, "blocked"
    live = [k for k, g in enumerate(cands) if g.feasible]
    if near and live:
        empty = OBB(np.array([0.0, 0.0, 1e3]), np.eye(3), np.zeros(3))  # for candidates with no gap above
        betw = [_between(vols[k], cands[k].depth, p.clearance) for k in live]
        between = [_world(b, cands[k].T_base_tcp) if b is not None else empty for k, b in zip(live, betw, strict=True)]
        palms = [_world(vols[k].palm, cands[k].T_base_tcp, p.clearance) for k in live]
        covered = penetration(stack(between), nb).max(axis=1, initial=-np.inf) > p.clearance
        palm = penetration(stack(palms), nb).max(axis=1, initial=-np.inf) > 0
        # the fingers' sweep over the descent (from `descent` m back along the approach), at the final pose
        swept = [OBB(f.centre - 0.5 * p.descent * cands[k].approach, f.R, f.half + np.array([0, 0, 0.5 * p.descent]))
                 for k in live for f in cands[k].fingers]
        pen2 = penetration(stack(swept), nb).reshape(len(live), 3, -1)
        shove = (pen2 > 0) & leaning[None, None, :] & (load[None, None, :] == 0) & (pen2 <= p.max_push)
        swept_hit = np.zeros((len(live), 1), bool)
        swept_gap = np.full((len(live), 1), CLEAR_CAP)
        mesh_shoves: list[dict[str, float]] = [{} for _ in live]
        if ns:
            covered |= mesh_hits(ns, between)
            palm |= mesh_hits(ns, palms)
            swept_parts = [OBB(q.centre - 0.5 * p.descent * cands[k].approach, q.R,
                               q.half + np.array([0, 0, 0.5 * p.descent]))
                           for k in live for q in (_world(f, cands[k].T_base_tcp, p.clearance + POINT_MARGIN)
                                                   for f in parts[k])]
            lands, shoves = meet(ns, swept_parts, p.yield_tilt, p.mesh_push)
            swept_hit = (lands > 0).reshape(len(live), -1)
            swept_gap = mesh_gap(ns, swept_parts, CLEAR_CAP).reshape(len(live), -1)
            n_parts = len(parts[live[0]])
            for i in range(len(live)):
                for d in shoves[i * n_parts:(i + 1) * n_parts]:
                    for name, m in d.items():
                        mesh_shoves[i][name] = max(mesh_shoves[i].get(name, 0.0), m)
        for i, k in enumerate(live):
            g = cands[k]
            if covered[i]:
                g.feasible, g.reason = False, "covered"
            elif palm[i]:
                g.feasible, g.reason = False, "palm"
            elif np.any((pen2[i] > 0) & ~shove[i]) or swept_hit[i].any():  # a finger would land on the way down
                g.feasible, g.reason = False, "blocked"
            else:
                touched = pen2[i].max(axis=0, initial=-np.inf)
                g.pushes = {solid[j].name: float(touched[j]) for j in np.flatnonzero(touched > 0)} | mesh_shoves[i]
                free = pen2[i][pen2[i] <= 0]
                g.clearance = float(min(-free.max(), CLEAR_CAP)) if free.size else CLEAR_CAP
                g.clearance = min(g.clearance, float(swept_gap[i].min()))
    for g in cands:
        if g.feasible and not near:
            g.clearance = CLEAR_CAP
    out = cands
    d_max = max(p.depths)
    for g in out:
        if g.feasible:
            x = g.T_base_tcp[:3, 0]
            dyaw = abs((np.arctan2(x[1], x[0]) - ref_yaw + np.pi) % (2 * np.pi) - np.pi)
            g.cost = (w.push * sum(g.pushes.values()) / 0.01 + w.depth * max(d_max - g.depth, 0.0) / d_max
                      + w.tilt * g.tilt / p.max_tilt + w.shift * abs(g.shift) / max(max(p.shifts), 1e-9)
                      + w.clearance * (1.0 - g.clearance / CLEAR_CAP) + w.yaw * dyaw / np.pi
                      + w.width * g.width / p.max_width
                      + w.tight * float(g.open_gap - g.width < 2 * p.open_margin - 1e-9)
                      + w.lever * g.lever / p.max_lever + w.contact * (1.0 - g.contact))
    return sorted(out, key=lambda g: (not g.feasible, g.cost))


def _covered(box: Box) -> Grasp:
    """A stand-in candidate for a mesh object something rests on (its own candidates are not
    generated: none could be lifted)."""
    T = np.eye(4)
    T[:3, 3] = np.asarray(box.pos, float)
    return Grasp(T, 0.0, 0, float(box.pos[2]), 0.0, shaped=True, feasible=False, reason="covered")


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

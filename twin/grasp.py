"""Top-down pinch grasps from an object's box, and the finger-volume check (pure functions).

Frames: boxes and grasps are in the base frame (m). A grasp is the TCP pose ``T_base_tcp`` at
the pinch: TCP z points down (approach), TCP x is the closing axis (finger A on +x, B/C on -x).

For a box with rotation ``R`` (columns = box axes) the axis most aligned with world z is "up";
each of the two others is a candidate closing axis with width = the box's extent along it.
Candidates whose width fits ``max_width`` are tried narrowest first; the TCP sits on the box's
vertical centre line, ``depth`` below its top face. Each finger (A; B+C side by side) is
modelled as an oriented box from the pad's bottom up to ``corridor`` above the top face, at
``width/2 + open_margin`` beside the object (the pinch is pre-opened only that far), plus the
space between the fingers above the top face: another object intersecting one of these
volumes makes the candidate infeasible (separating-axis test on oriented boxes).

Non-cuboids (a box with ``points``, its surface in the box frame): for each horizontal closing
axis x (narrow side first) and TCP y = z_down × x, the object is sliced every ``slice_step``
along y. At slice s the pad centre sits ``depth`` below the slice's top (half way down a thinner
slice, never lower than ``table_clearance`` above the table for the pad bottom); finger A closes
to c_A = max x·p over the object's points within finger A's width of s and above the pad bottom,
B/C to c_B = min x·p within their width. The grasp is centred between them, its width c_A − c_B
must fit ``max_width``, and the pad band itself must hold material spanning ``solid_fraction`` of
that width ("solid there"). Slices are tried nearest the points' centroid first (in 2 cm bins,
narrowest first within a bin), and only within
``max_lever`` of it: a pinch holds little torque about its closing axis (one contact per pad on
a mesh, torsional friction only), so a long lever lets the object swing down. Neighbours with
``points`` collide with a finger volume when one of their points lies inside it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.interface import Box
from twin.physics import TABLE_TOP_Z
from twin.transforms import quat_to_matrix

Z_DOWN = np.array([0.0, 0.0, -1.0])


@dataclass(frozen=True)
class GraspParams:
    max_width: float = 0.105  # m, widest box side that the open pinch takes with margin
    open_margin: float = 0.008  # m, pad-to-object gap on each side during the approach
    depth: float = 0.025  # m, TCP (pad centre) below the top face
    pad_height: float = 0.03  # m, pad extent along the approach
    finger_thickness: float = 0.024  # m, finger extent along the closing axis (22 mm distal + pad)
    finger_width_a: float = 0.045  # m, finger A extent across the closing axis
    finger_width_bc: float = 0.11  # m, fingers B + C side by side
    corridor: float = 0.12  # m, how far above the top face the finger volumes extend
    clearance: float = 0.002  # m, extra gap required between fingers and neighbours
    # non-cuboid (shape) grasps only:
    slice_step: float = 0.005  # m, spacing of the slices along the grasp's y axis
    pad_half_width: float = 0.014  # m, half the pad's extent along the grasp's y axis
    min_width: float = 0.008  # m, thinnest material worth pinching
    solid_fraction: float = 0.6  # material in the pad band must span this share of the width
    max_lever: float = 0.06  # m, horizontal distance grasp point – centroid (the pinch resists little torque)
    table_z: float = TABLE_TOP_Z  # m
    table_clearance: float = 0.004  # m, pad bottom above the table


@dataclass(frozen=True)
class OBB:
    """Oriented box: centre (3,), rotation (3, 3) with the box axes as columns, half extents (3,)."""

    centre: np.ndarray
    R: np.ndarray
    half: np.ndarray


@dataclass(frozen=True)
class Grasp:
    T_base_tcp: np.ndarray  # 4x4 pinch pose
    width: float  # m, object extent along the closing axis
    axis: int  # index of the box axis used as closing axis
    top_z: float  # m, the top of the object
    fingers: tuple[OBB, ...]  # finger volumes checked at this grasp
    open_gap: float = 0.125  # m, pad gap to open to before descending


def box_obb(box: Box, inflate: float = 0.0) -> OBB:
    return OBB(np.asarray(box.pos, float), quat_to_matrix(box.quat), 0.5 * np.asarray(box.size, float) + inflate)


def obb_overlap(a: OBB, b: OBB) -> bool:
    """Separating-axis test: True when the two oriented boxes intersect."""
    t = b.centre - a.centre
    axes = [a.R[:, i] for i in range(3)] + [b.R[:, i] for i in range(3)]
    axes += [np.cross(a.R[:, i], b.R[:, j]) for i in range(3) for j in range(3)]
    for u in axes:
        n = np.linalg.norm(u)
        if n < 1e-9:
            continue
        u = u / n
        ra = np.sum(a.half * np.abs(a.R.T @ u))
        rb = np.sum(b.half * np.abs(b.R.T @ u))
        if abs(t @ u) > ra + rb:
            return False
    return True


def _up_axis(R: np.ndarray) -> int:
    return int(np.argmax(np.abs(R[2, :])))


def top_z(box: Box) -> float:
    """Height of the highest point of the box (m)."""
    R = quat_to_matrix(box.quat)
    return float(box.pos[2] + np.sum(0.5 * np.asarray(box.size) * np.abs(R[2, :])))


def grasp_candidates(box: Box, params: GraspParams, ref_yaw: float = 0.0) -> list[Grasp]:
    """Top-down pinch candidates across the box's horizontal axes, narrowest first; TCP x yaw
    chosen within ±90° of ``ref_yaw`` (less wrist rotation)."""
    R = quat_to_matrix(box.quat)
    size = np.asarray(box.size, float)
    up = _up_axis(R)
    top = top_z(box)
    out = []
    for ax in sorted((i for i in range(3) if i != up), key=lambda i: size[i]):
        width = float(size[ax])
        if width > params.max_width:
            continue
        x = R[:, ax].copy()
        x[2] = 0.0
        x /= np.linalg.norm(x)
        yaw = np.arctan2(x[1], x[0])
        if np.cos(yaw - ref_yaw) < 0:
            x = -x
        z = Z_DOWN
        y = np.cross(z, x)
        T = np.eye(4)
        T[:3, :3] = np.column_stack([x, y, z])
        T[:3, 3] = [box.pos[0], box.pos[1], top - min(params.depth, 0.5 * float(size[up]))]
        gap = width + 2 * params.open_margin
        out.append(Grasp(T, width, ax, top, finger_volumes(T, gap, top, params), gap))
    return out


def shape_candidates(box: Box, params: GraspParams, ref_yaw: float = 0.0) -> list[Grasp]:
    """Top-down pinch candidates for a box with ``points`` (see the module docstring): closing
    axes narrow side first, slices nearest the centroid first."""
    assert box.points is not None
    R = quat_to_matrix(box.quat)
    pos = np.asarray(box.pos, float)
    rel = np.asarray(box.points, float) @ R.T  # world offsets from the box centre
    z = pos[2] + rel[:, 2]
    size = np.asarray(box.size, float)
    up = _up_axis(R)
    centroid = rel.mean(axis=0)
    out: list[Grasp] = []
    for ax in sorted((i for i in range(3) if i != up), key=lambda i: size[i]):
        x = R[:, ax].copy()
        x[2] = 0.0
        if np.linalg.norm(x) < 1e-6:
            continue
        x /= np.linalg.norm(x)
        if np.cos(np.arctan2(x[1], x[0]) - ref_yaw) < 0:
            x = -x
        y = np.cross(Z_DOWN, x)
        c, ly = rel @ x, rel @ y
        found = []
        for s in np.arange(ly.min(), ly.max() + 1e-9, params.slice_step):
            g = _slice_grasp(pos, x, y, c, ly, z, float(s), ax, params)
            if g is not None and abs(s - centroid @ y) <= params.max_lever:
                found.append((abs(s - centroid @ y), g.width, g))
        out += [g for _, _, g in sorted(found, key=lambda t: (round(t[0] / 0.02), t[1]))]
    return out


def _slice_grasp(pos: np.ndarray, x: np.ndarray, y: np.ndarray, c: np.ndarray, ly: np.ndarray, z: np.ndarray,
                 s: float, ax: int, params: GraspParams) -> Grasp | None:
    pad = np.abs(ly - s) <= params.pad_half_width
    if not pad.any():
        return None
    t, b = float(z[pad].max()), float(z[pad].min())
    zg = max(t - min(params.depth, 0.5 * (t - b)), params.table_z + 0.5 * params.pad_height + params.table_clearance)
    above = z >= zg - 0.5 * params.pad_height
    side_a = above & (np.abs(ly - s) <= 0.5 * params.finger_width_a)
    side_bc = above & (np.abs(ly - s) <= 0.5 * params.finger_width_bc)
    band = pad & (np.abs(z - zg) <= 0.5 * params.pad_height)
    if not (side_a.any() and band.any()):
        return None
    c_a, c_b = float(c[side_a].max()), float(c[side_bc].min())
    width = c_a - c_b
    if not params.min_width <= width <= params.max_width:
        return None
    if float(np.ptp(c[band])) < params.solid_fraction * width:
        return None
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(Z_DOWN, x), Z_DOWN])
    T[:3, 3] = pos + 0.5 * (c_a + c_b) * x + s * y
    T[2, 3] = zg
    top = float(z[side_bc].max())
    gap = width + 2 * params.open_margin
    return Grasp(T, width, ax, top, finger_volumes(T, gap, top, params), gap)


def _hits(finger: OBB, other: Box, other_obb: OBB) -> bool:
    """Finger volume against a neighbour: its box, then (when known) its surface points."""
    if not obb_overlap(finger, other_obb):
        return False
    if other.points is None:
        return True
    p = (np.asarray(other.points) @ other_obb.R.T + other_obb.centre - finger.centre) @ finger.R
    return bool(np.any(np.all(np.abs(p) <= finger.half, axis=1)))


def finger_volumes(T_base_tcp: np.ndarray, gap: float, top: float, params: GraspParams) -> tuple[OBB, ...]:
    """Finger A, fingers B+C (boxes beside the pinch point for a pad gap ``gap``) and the space
    between them above the object's top (``top`` .. ``top + corridor``)."""
    R = T_base_tcp[:3, :3]
    p = T_base_tcp[:3, 3]
    bottom = p[2] - 0.5 * params.pad_height
    height = (top + params.corridor) - bottom
    zc = bottom + 0.5 * height
    off = 0.5 * gap + 0.5 * params.finger_thickness
    vols = []
    for side, width in ((+1.0, params.finger_width_a), (-1.0, params.finger_width_bc)):
        c = p + side * off * R[:, 0]
        c[2] = zc
        c_ = params.clearance
        half = np.array([0.5 * params.finger_thickness + c_, 0.5 * width + c_, 0.5 * height])
        vols.append(OBB(c, R, half))
    # The space between the fingers above the object (the palm comes down into it).
    over_lo, over_hi = top + params.clearance, top + params.corridor
    c = p.copy()
    c[2] = 0.5 * (over_lo + over_hi)
    half = np.array([0.5 * gap + params.finger_thickness, 0.5 * params.finger_width_bc, 0.5 * (over_hi - over_lo)])
    vols.append(OBB(c, R, half))
    return tuple(vols)


def plan_grasp(box: Box, others: list[Box], params: GraspParams | None = None,
               ref_yaw: float = 0.0) -> tuple[Grasp | None, str]:
    """The first candidate whose finger volumes are free of ``others``; (None, reason) if none.

    Boxes with ``points`` are planned by `shape_candidates`, plain boxes by `grasp_candidates`.
    Reasons: ``"too_wide"`` (no side / slice fits the opening), ``"blocked"`` (every candidate's
    finger volumes intersect another object)."""
    params = params or GraspParams()
    shaped = box.points is not None
    cands = shape_candidates(box, params, ref_yaw) if shaped else grasp_candidates(box, params, ref_yaw)
    if not cands:
        return None, "too_wide"
    if not shaped:
        obbs = [box_obb(o) for o in others]
        for g in cands:
            if not any(obb_overlap(f, o) for f in g.fingers for o in obbs):
                return g, ""
        return None, "blocked"
    near = [(o, box_obb(o)) for o in others
            if np.linalg.norm(np.asarray(o.pos) - np.asarray(box.pos)) < 0.5 * (np.linalg.norm(o.size)
                                                                                + np.linalg.norm(box.size)) + 0.3]
    for g in cands:
        if not any(_hits(f, o, ob) for f in g.fingers for o, ob in near):
            return g, ""
    return None, "blocked"


def covering(box: Box, others: list[Box], margin: float = 0.005) -> list[str]:
    """Names of objects that lie above ``box`` and overlap its footprint (they cover it)."""
    me = box_obb(box)
    column = OBB(me.centre + np.array([0, 0, 0.5]), me.R, me.half + np.array([-margin, -margin, 0.5]))
    return [o.name for o in others if o.pos[2] > box.pos[2] and obb_overlap(column, box_obb(o))]

"""Top-down pinch grasps from an object's box, and the finger-volume check (pure functions).

Frames: boxes and grasps are in the base frame (m). A grasp is the TCP pose ``T_base_tcp`` at
the pinch: TCP z points down (approach), TCP x is the closing axis (finger A on +x, B/C on -x).

For a box with rotation ``R`` (columns = box axes) the axis most aligned with world z is "up";
each of the two others is a candidate closing axis with width = the box's extent along it.
Candidates whose width fits ``max_width`` are tried narrowest first; the TCP sits on the box's
vertical centre line, ``depth`` below its top face. Each finger (A; B+C side by side) is
modelled as an oriented box from the pad's bottom up to ``corridor`` above the top face, at
``width/2 + clearance`` beside the object when open: another object intersecting one of these
volumes makes the candidate infeasible (separating-axis test on oriented boxes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.interface import Box
from twin.transforms import quat_to_matrix

Z_DOWN = np.array([0.0, 0.0, -1.0])


@dataclass(frozen=True)
class GraspParams:
    max_width: float = 0.105  # m, widest box side that the open pinch takes with margin
    open_gap: float = 0.125  # m, pad gap of the open pinch during approach
    depth: float = 0.025  # m, TCP (pad centre) below the top face
    pad_height: float = 0.03  # m, pad extent along the approach
    finger_thickness: float = 0.03  # m, finger extent along the closing axis
    finger_width_a: float = 0.045  # m, finger A extent across the closing axis
    finger_width_bc: float = 0.11  # m, fingers B + C side by side
    corridor: float = 0.12  # m, how far above the top face the finger volumes extend
    clearance: float = 0.002  # m, extra gap required between fingers and neighbours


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
        out.append(Grasp(T, width, ax, top, finger_volumes(T, params.open_gap, top, params)))
    return out


def finger_volumes(T_base_tcp: np.ndarray, gap: float, top: float, params: GraspParams) -> tuple[OBB, ...]:
    """Finger A and fingers B+C as boxes beside the pinch point for a pad gap ``gap``."""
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
    return tuple(vols)


def plan_grasp(box: Box, others: list[Box], params: GraspParams | None = None,
               ref_yaw: float = 0.0) -> tuple[Grasp | None, str]:
    """The first candidate whose finger volumes are free of ``others``; (None, reason) if none.

    Reasons: ``"too_wide"`` (no side fits the opening), ``"blocked"`` (every candidate's finger
    volumes intersect another object)."""
    params = params or GraspParams()
    cands = grasp_candidates(box, params, ref_yaw)
    if not cands:
        return None, "too_wide"
    obbs = [box_obb(o) for o in others]
    for g in cands:
        if not any(obb_overlap(f, o) for f in g.fingers for o in obbs):
            return g, ""
    return None, "blocked"


def covering(box: Box, others: list[Box], margin: float = 0.005) -> list[str]:
    """Names of objects that lie above ``box`` and overlap its footprint (they cover it)."""
    me = box_obb(box)
    column = OBB(me.centre + np.array([0, 0, 0.5]), me.R, me.half + np.array([-margin, -margin, 0.5]))
    return [o.name for o in others if o.pos[2] > box.pos[2] and obb_overlap(column, box_obb(o))]

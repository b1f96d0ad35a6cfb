"""Pinch grasp candidates from an object's box (pure functions).

Frames: boxes and grasps are in the base frame (m). A grasp is the TCP pose ``T_base_tcp`` at
the pinch: TCP z is the approach (pointing into the object), TCP x the closing axis (finger A on
+x, B and C on −x), y = z × x; the pads' centres lie on the TCP.

Cuboids (`cuboid_candidates`). For a box with rotation ``R`` (columns = box axes) every axis
``a`` whose extent (the grasp width) fits ``max_width`` and that lies within ``max_tilt`` of
horizontal is a closing axis, taken with both signs (finger A on either face). The pads stay
parallel to the two faces normal to ``a``, so the approach z must be ⟂ a: ``z0`` = world down
projected on the plane ⟂ a (the most vertical choice), then rotated about x by each of
``approach_tilts`` and by the angles that align z with the object's own axes (a tilted box is
approached along its own up axis), keeping tilts from vertical ≤ ``max_tilt``. Along the face
the TCP is shifted by ``shifts`` (m, along y; the pad must stay on the face), the pinch pre-opened
by ``open_margin`` or by the tighter ``tight_margin`` per side (fingers into narrow gaps); along the approach
it sits ``depth`` below the point where the line through the (shifted) face centre enters the box,
for each of ``depths`` (at most half the face's extent along the approach, for flat objects).

Non-cuboids (a box with ``points``): `twin.skill.mesh_grasp`.

Which candidate to take is decided by `twin.skill.grasp_rank` (clearance, displacement of neighbours).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from twin.geometry.box import Box
from twin.geometry.obb import OBB
from twin.geometry.transforms import quat_to_matrix
from twin.sim.physics import TABLE_TOP_Z

Z_DOWN = np.array([0.0, 0.0, -1.0])


@dataclass(frozen=True)
class GraspParams:
    max_width: float = 0.105  # m, widest side the open pinch (124.7 mm) takes with margin
    min_width: float = 0.008  # m, thinnest material worth pinching
    open_margin: float = 0.008  # m, pad-to-object gap on each side during the approach
    tight_margin: float = 0.004  # m, the narrower pre-opening tried as well (fingers into tight gaps)
    depths: tuple[float, ...] = (0.025,)  # m, planned pad depths below the top (ranking retreats from them)
    min_depth: float = 0.004  # m, shallowest pinch accepted after a retreat (pad still 20 mm on the face)
    pad_half: tuple[float, float] = (0.014, 0.016)  # m, pad half extents along TCP y and z
    min_pad_contact: float = 0.6  # share of the pad area that must lie on the face
    max_tilt: float = np.radians(45.0)  # rad, approach away from vertical (UR5e wrist over the cell)
    approach_tilts: tuple[float, ...] = tuple(np.radians(a) for a in (0.0, 15.0, -15.0, 30.0, -30.0, 45.0, -45.0))
    # rad, about the closing axis
    shifts: tuple[float, ...] = (0.0, 0.012, -0.012, 0.024, -0.024)  # m, along the face (TCP y)
    clearance: float = 0.002  # m, finger-to-neighbour gap that counts as free
    max_push: float = 0.012  # m, how far a finger may shove a neighbour that can yield
    mesh_push: float = 0.012  # m, the same for a mesh neighbour (shoved on its steep, unloaded sides)
    descent: float = 0.10  # m of approach the fingers sweep before the pinch (the skill's pre-grasp distance)
    yield_tilt: float = np.radians(35.0)  # rad: a neighbour leaning more (friction angle atan 0.6 = 31°) yields
    table_clearance: float = 0.004  # m, finger tips above the table
    table_z: float = TABLE_TOP_Z  # m
    # grasps planned on a mesh (twin.skill.mesh_grasp) only:
    depth: float = 0.025  # m, the deepest pad centre below the first material
    mesh_depths: tuple[float, ...] = (0.025, 0.015)  # m, pad depths tried per slice
    deep_depths: tuple[float, ...] = (0.05, 0.08)  # m, tried as well where the object is taller than `tall`
    tall: float = 0.09  # m along the approach
    pad_height: float = 0.03  # m, pad extent along the approach
    pad_overlap: float = 0.008  # m of the pad that must reach past the first material (flat objects)
    finger_width_a: float = 0.045  # m, finger A extent across the closing axis (slice test)
    finger_width_bc: float = 0.11  # m, fingers B + C side by side (slice test)
    mesh_slice_step: float = 0.01  # m, spacing of the slices along the grasp's y axis
    pad_half_width: float = 0.014  # m, half the pad's extent along the grasp's y axis
    contact_tol: float = 0.003  # m: material this close to the outermost counts as under the pad
    cone: float = np.radians(25.0)  # rad, contact normals within this of the closing axis (friction atan 0.6 = 31°)
    max_lever: float = 0.06  # m, arm of gravity about the closing axis
    normal_axes: int = 3  # closing axes from the densest normal directions, beside the box axes
    mesh_tilts: tuple[float, ...] = tuple(np.radians(a) for a in (20.0, -20.0))  # rad, about the closing axis
    per_frame: int = 5  # best slices kept per (closing axis, approach), ``spread`` apart
    spread: float = 0.015  # m between the slices kept per frame
    max_candidates: int = 120  # mesh candidates handed to the ranking


@dataclass
class Grasp:
    """One pinch candidate and, once ranked, its verdict. ``depth`` is the planned pad depth
    below the object's top along the approach; ranking may make it shallower (``retreat``)."""

    T_base_tcp: np.ndarray  # 4x4 pinch pose
    width: float  # m, object extent along the closing axis
    axis: int  # index of the box axis used as closing axis
    top_z: float  # m, the top of the object
    open_gap: float  # m, pad gap to open to before descending
    depth: float = 0.025  # m
    tilt: float = 0.0  # rad, approach away from vertical
    shift: float = 0.0  # m, along the face
    shaped: bool = False
    fingers: tuple[OBB, ...] = ()  # finger volumes (base frame) at the final pose, once ranked
    feasible: bool = True
    reason: str = ""  # why not feasible: covered, blocked, palm, table
    cost: float = 0.0  # lower is better (twin.skill.grasp_rank)
    retreat: float = 0.0  # m the pose was moved back along the approach to clear landing fingers
    pushes: dict[str, float] = field(default_factory=dict)  # neighbour -> how far a finger shoves it (m)
    clearance: float = 0.0  # m, smallest gap to an untouched neighbour (capped)
    lever: float = 0.0  # m, arm of gravity about the closing axis (mesh grasps; cuboids: 0)
    contact: float = 1.0  # share of the pads on material (mesh grasps; cuboids: 1)

    @property
    def approach(self) -> np.ndarray:
        return self.T_base_tcp[:3, 2]

    def pose(self) -> list[float]:
        """The pinch pose as UR's ``[x, y, z, rx, ry, rz]`` (rounded to 1 µm / 1 µrad: a key)."""
        from twin.geometry.transforms import T_to_pose

        return [round(float(v), 6) for v in T_to_pose(self.T_base_tcp)]


def box_rotation(box: Box) -> np.ndarray:
    return quat_to_matrix(box.quat)


def up_axis(R: np.ndarray) -> int:
    return int(np.argmax(np.abs(R[2, :])))


def top_z(box: Box) -> float:
    """Height of the highest point of the box (m)."""
    R = quat_to_matrix(box.quat)
    return float(box.pos[2] + np.sum(0.5 * np.asarray(box.size) * np.abs(R[2, :])))


def _about(axis: np.ndarray, v: np.ndarray, theta: float) -> np.ndarray:
    """``v`` (⟂ axis) rotated by ``theta`` about the unit ``axis``."""
    return np.cos(theta) * v + np.sin(theta) * np.cross(axis, v)


def _entry(c: np.ndarray, R: np.ndarray, half: np.ndarray, p: np.ndarray, up: np.ndarray) -> float:
    """Distance from ``p`` (inside the box) along ``up`` to the box surface."""
    local_p, local_u = R.T @ (p - c), R.T @ up
    with np.errstate(divide="ignore"):
        t = np.where(local_u > 1e-9, (half - local_p) / local_u,
                     np.where(local_u < -1e-9, (-half - local_p) / local_u, np.inf))
    return float(np.min(t))


def pad_contact(c: np.ndarray, R: np.ndarray, half: np.ndarray, axis: int, T: np.ndarray,
                pad_half: tuple[float, float], n: int = 5) -> np.ndarray:
    """Share of the pad rectangle (TCP y–z plane, ``pad_half`` m) lying on the faces ⟂ ``axis``,
    for one pose ``T`` (4, 4) or a stack of poses (K, 4, 4)."""
    T = np.asarray(T, float).reshape(-1, 4, 4)
    u = np.linspace(-pad_half[0], pad_half[0], n)
    v = np.linspace(-pad_half[1], pad_half[1], n)
    uu, vv = (g.reshape(1, -1, 1) for g in np.meshgrid(u, v))
    pts = T[:, None, :3, 3] + uu * T[:, None, :3, 1] + vv * T[:, None, :3, 2]  # (K, n*n, 3)
    local = (pts - c) @ R
    others = [k for k in range(3) if k != axis]
    return np.mean(np.all(np.abs(local[..., others]) <= half[others] + 1e-9, axis=-1), axis=-1)


def cuboid_candidates(box: Box, params: GraspParams) -> list[Grasp]:
    """Every cuboid pinch candidate of ``box`` (see the module docstring), unranked."""
    R = box_rotation(box)
    c, size = np.asarray(box.pos, float), np.asarray(box.size, float)
    half, top = 0.5 * size, top_z(box)
    out: list[Grasp] = []
    for ax in range(3):
        width = float(size[ax])
        if not params.min_width <= width <= params.max_width or abs(R[2, ax]) > np.sin(params.max_tilt):
            continue
        poses, meta = [], []
        for sign in (1.0, -1.0):
            x = sign * R[:, ax]
            z0 = Z_DOWN - (Z_DOWN @ x) * x
            z0 /= np.linalg.norm(z0)
            own = [float(np.arctan2(s * R[:, k] @ np.cross(x, z0), s * R[:, k] @ z0))
                   for k in range(3) if k != ax for s in (1.0, -1.0)]
            thetas = sorted({round(float(t), 6) for t in [*params.approach_tilts, *own]}, key=abs)
            for theta in thetas:
                z = _about(x, z0, theta)
                tilt = float(np.arccos(np.clip(z @ Z_DOWN, -1.0, 1.0)))
                if tilt > params.max_tilt + 1e-6:
                    continue
                y = np.cross(z, x)
                for shift in params.shifts:
                    p0 = c + shift * y
                    if np.any(np.abs(R.T @ (p0 - c)) > half + 1e-9):
                        continue
                    lam = _entry(c, R, half, p0, -z)
                    span = lam + _entry(c, R, half, p0, z)  # the face's extent along the approach
                    for depth in sorted({min(d, 0.5 * span) for d in params.depths}, reverse=True):
                        T = np.eye(4)
                        T[:3, :3] = np.column_stack([x, y, z])
                        T[:3, 3] = p0 - (lam - depth) * z
                        poses.append(T)
                        meta.append((depth, tilt, shift))
        if not poses:
            continue
        on_face = pad_contact(c, R, half, ax, np.array(poses), params.pad_half) >= params.min_pad_contact
        margins = sorted({params.open_margin, params.tight_margin}, reverse=True)
        out += [Grasp(T, width, ax, top, width + 2 * m, d, t, s)
                for T, (d, t, s), ok in zip(poses, meta, on_face, strict=True) if ok for m in margins]
    return out


def covering(box: Box, others: list[Box], margin: float = 0.005) -> list[str]:
    """Names of objects that lie above ``box`` and overlap its footprint (they cover it)."""
    from twin.geometry.obb import box_obb, column, overlap

    me = box_obb(box)
    above = column(OBB(me.centre, me.R, me.half - margin), shrink=1.0)  # its shadow, a margin in
    return [o.name for o in others if o.pos[2] > box.pos[2] and overlap(above, box_obb(o))]

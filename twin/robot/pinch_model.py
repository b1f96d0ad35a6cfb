"""The space the 3F's pinch occupies, in the TCP frame, read off the gripper's own MJCF.

Grasp planning checks neighbours against the fingers *as modelled*, not against hand-typed
sizes: for a position request (0–255) the finger joints are set as `twin.robot.sim_gripper` drives them
in pinch mode (joint_1 linear in the request, joint_2 = 0.05 + 0.25 (joint_1 − 0.0495),
joint_3 = −0.06 − 1.25 (joint_1 − 0.0495), scissor 0.16 rad), forward kinematics runs on the
gripper-only model, and every collision geom of a finger (knuckle, three phalanges, pad) is
bounded in the TCP frame. Each finger becomes one box: the axis-aligned hull (in the TCP frame)
of its geoms' corners. The palm (housing) is one more box.

TCP frame: origin at the pinch point (pad centres), z along the approach (out of the flange),
x the closing axis (finger A on +x, B and C on −x), y = z × x. Negative z is towards the palm.
Results are cached per request.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

from twin.geometry.obb import OBB
from twin.robot.interface import GripperMode
from twin.robot.sim_gripper import J1_CLOSED, J1_OPEN, SCISSOR_ANGLE, pinch_gap_to_position
from twin.sim.assets import asset_path

FINGERS = ("a", "b", "c")


@dataclass(frozen=True)
class PinchVolumes:
    """Boxes in the TCP frame (m) for one opening: ``fingers`` A, B, C and the ``palm``;
    ``gap`` the pad-to-pad distance (m); ``tip_z`` the lowest finger point along the approach."""

    gap: float
    fingers: tuple[OBB, OBB, OBB]
    palm: OBB

    @property
    def tip_z(self) -> float:
        return float(max(f.centre[2] + f.half[2] for f in self.fingers))

    @property
    def knuckle_z(self) -> float:
        """Highest finger point (towards the palm), z in the TCP frame (negative)."""
        return float(min(f.centre[2] - f.half[2] for f in self.fingers))


@lru_cache(maxsize=1)
def _model() -> tuple[mujoco.MjModel, mujoco.MjData]:
    m = mujoco.MjModel.from_xml_path(str(asset_path("robotiq_3f")))
    return m, mujoco.MjData(m)


def _hull(corners: np.ndarray) -> OBB:
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    return OBB(0.5 * (lo + hi), np.eye(3), 0.5 * (hi - lo))


def _corners(m: mujoco.MjModel, d: mujoco.MjData, g: int, R_t: np.ndarray, p_t: np.ndarray) -> np.ndarray:
    size = m.geom_size[g] if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX else np.full(3, m.geom_rbound[g])
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    local = signs * size
    world = d.geom_xpos[g] + local @ d.geom_xmat[g].reshape(3, 3).T
    return (world - p_t) @ R_t  # rows in the TCP frame


def _posed(position: int) -> tuple[mujoco.MjModel, mujoco.MjData, np.ndarray, np.ndarray]:
    """The gripper-only model with the pinch at request ``position``, and its TCP's rotation
    and position (world of that model)."""
    m, d = _model()
    q1 = J1_OPEN + position / 255.0 * (J1_CLOSED - J1_OPEN)
    for f in FINGERS:
        for k, q in ((1, q1), (2, 0.05 + 0.25 * (q1 - 0.0495)), (3, -0.06 - 1.25 * (q1 - 0.0495))):
            d.qpos[m.jnt_qposadr[m.joint(f"finger_{f}_joint_{k}").id]] = q
    for s in ("scissor_b", "scissor_c"):
        d.qpos[m.jnt_qposadr[m.joint(s).id]] = SCISSOR_ANGLE[GripperMode.PINCH]
    mujoco.mj_kinematics(m, d)
    tcp = m.site("tcp").id
    return m, d, d.site_xmat[tcp].reshape(3, 3).copy(), d.site_xpos[tcp].copy()


@lru_cache(maxsize=256)
def volumes_at(position: int) -> PinchVolumes:
    """Finger and palm boxes (TCP frame) with the pinch at request ``position`` (0–255)."""
    m, d, R_t, p_t = _posed(position)
    fingers = []
    for f in FINGERS:
        geoms = [g for g in range(m.ngeom) if m.geom_contype[g] and (m.geom(g).name.startswith(f"finger_{f}_")
                                                                      or m.geom(g).name == f"pad_{f}")]
        fingers.append(_hull(np.vstack([_corners(m, d, g, R_t, p_t) for g in geoms])))
    palm = _hull(np.vstack([_corners(m, d, m.geom(n).id, R_t, p_t) for n in ("palm", "coupling")]))
    pad_a, pad_b = m.geom("pad_a").id, m.geom("pad_b").id
    gap = float(((d.geom_xpos[pad_a] - d.geom_xpos[pad_b]) @ R_t)[0] - m.geom_size[pad_a][0] - m.geom_size[pad_b][0])
    return PinchVolumes(gap, (fingers[0], fingers[1], fingers[2]), palm)


@lru_cache(maxsize=16)
def finger_parts(position: int = 255) -> tuple[OBB, ...]:
    """Every collision geom of the three fingers (knuckle, phalanges, pad) as its own box in the
    TCP frame at request ``position``: a tighter model than the one box per finger of
    `volumes_at`, for pushes whose fingers pass close under an overhang."""
    m, d, R_t, p_t = _posed(position)
    return tuple(_hull(_corners(m, d, g, R_t, p_t)) for g in range(m.ngeom)
                 if m.geom_contype[g] and any(m.geom(g).name.startswith(f"finger_{f}_") or m.geom(g).name == f"pad_{f}"
                                              for f in FINGERS))


@lru_cache(maxsize=16)
def finger_corners(position: int = 255) -> tuple[np.ndarray, ...]:
    """The eight corners (8, 3) of every finger collision geom (the parts of `finger_parts`, in
    the same order), TCP frame, at request ``position``: the slanted phalanges as they are, not
    their axis-aligned hulls. Corner k has signs (−1)^(1 + bit) per axis, bits 4, 2, 1 = x, y, z
    of the geom's own frame: corners that differ in one bit share an edge."""
    m, d, R_t, p_t = _posed(position)
    return tuple(_corners(m, d, g, R_t, p_t) for g in range(m.ngeom)
                 if m.geom_contype[g] and any(m.geom(g).name.startswith(f"finger_{f}_") or m.geom(g).name == f"pad_{f}"
                                              for f in FINGERS))


@lru_cache(maxsize=1)
def finger_spans(band: float = 0.045) -> tuple[tuple[float, float], ...]:
    """Per finger A, B, C: the y interval (m, TCP frame) covered by its parts within ``band`` of
    the finger tips (distal phalanx, pad, lower medial) at a mid opening: where each finger meets
    an object while closing. A sits in the middle, B and C either side of a 3 cm gap."""
    m, d, R_t, p_t = _posed(128)
    tip = volumes_at(128).tip_z
    out = []
    for f in FINGERS:
        ys = [_corners(m, d, g, R_t, p_t) for g in range(m.ngeom) if m.geom_contype[g]
              and (m.geom(g).name.startswith(f"finger_{f}_") or m.geom(g).name == f"pad_{f}")]
        near = [c[:, 1] for c in ys if c[:, 2].max() >= tip - band]
        out.append((float(min(y.min() for y in near)), float(max(y.max() for y in near))))
    return tuple(out)


@lru_cache(maxsize=1)
def pad_spans() -> tuple[tuple[float, float], ...]:
    """Per finger A, B, C: the y interval (m, TCP frame) of its pad, at a mid opening."""
    m, d, R_t, p_t = _posed(128)
    return tuple((float(c[:, 1].min()), float(c[:, 1].max()))
                 for c in (_corners(m, d, m.geom(f"pad_{f}").id, R_t, p_t) for f in FINGERS))


@lru_cache(maxsize=1)
def pad_span() -> tuple[float, float]:
    """Extent (m) of finger A's pad along the TCP z axis (the approach), (z_min, z_max): the pad
    reaches past the TCP by z_max and back towards the palm to z_min (< 0)."""
    m, d, R_t, p_t = _posed(128)
    c = _corners(m, d, m.geom("pad_a").id, R_t, p_t)
    return float(c[:, 2].min()), float(c[:, 2].max())


EDGES = tuple((i, i ^ b) for i in range(8) for b in (1, 2, 4) if i < i ^ b)  # the 12 edges of `finger_corners`' boxes


def lead(corners: tuple[np.ndarray, ...], tip_z: float, above: float) -> float:
    """How far the pinch reaches along +x (TCP frame, m) up to ``above`` m over the finger tips
    (``tip_z``: the tips' TCP-frame z, `PinchVolumes.tip_z`): the largest x of the finger geoms
    (``corners``: `finger_corners`) clipped to z ≥ tip_z − above — a vertex in that slab or an
    edge's crossing of its upper plane. The fingers slant outwards towards the palm (the closed
    pinch's knuckle stands 3.5 cm ahead of its tip), so a low box meets the distal phalanx and
    pad, a tall one a higher part further out."""
    cut = tip_z - max(above, 0.0) - 1e-9
    front = 0.0
    for c in corners:
        x = [float(v[0]) for v in c if v[2] >= cut]
        for i, j in EDGES:
            a, b = c[i], c[j]
            if (a[2] - cut) * (b[2] - cut) < 0.0:  # the edge crosses z = cut
                x.append(float(a[0] + (cut - a[2]) / (b[2] - a[2]) * (b[0] - a[0])))
        front = max(front, *x) if x else front
    return front


@lru_cache(maxsize=16)
def tip_lead(position: int = 255, band: float = 0.03) -> float:
    """`lead` at request ``position`` within ``band`` m of the finger tips: the front of the
    distal phalanx and pad, what touches a face when the closed pinch pushes with its tips (the
    boxes of `volumes_at` bound the whole finger, whose knuckle stands 3 cm further out)."""
    return lead(finger_corners(position), volumes_at(position).tip_z, band)


def volumes_for_gap(gap: float) -> PinchVolumes:
    """`volumes_at` for the request whose pinch pad gap is ``gap`` (m)."""
    return volumes_at(pinch_gap_to_position(gap))

"""UR5e forward kinematics with Universal Robots' own DH parameters, and its joint limits.

Frames: ``base`` is the controller's base frame (DH frame 0, z up along the shoulder-pan
axis; this project's MuJoCo world frame). ``flange`` is UR's ``tool0`` (DH frame 6): origin on
the tool flange face, z out of the flange. ROS's ``base_link`` is ``base`` rotated by pi about
z; it is not used here.

Standard (distal) DH, the convention of UR's article "DH parameters for calculations of
kinematics and dynamics": the transform from frame i-1 to frame i is

    A_i(q_i) = Rot_z(q_i) · Trans_z(d_i) · Trans_x(a_i) · Rot_x(alpha_i),

    T_base_flange(q) = A_1(q_1) · A_2(q_2) · … · A_6(q_6),

with the controller's joint angles used as the DH angles directly (no offsets). Lengths in m,
angles in rad. Limits: UR5e manual via Universal_Robots_ROS2_Description's
``config/ur5e/joint_limits.yaml`` (see ``assets/ur5e/README.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.errors import UsageError
from twin.geometry.transforms import matrix_to_rotvec
from twin.robot.interface import JOINT_NAMES, MAX_JOINT_SPEED, MotionFailure, MotionResult

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class DHParameters:
    """Standard DH table of a 6-joint arm: ``a`` (m), ``d`` (m), ``alpha`` (rad), each (6,)."""

    a: tuple[float, ...]
    d: tuple[float, ...]
    alpha: tuple[float, ...]


UR5E_DH = DHParameters(
    a=(0.0, -0.425, -0.3922, 0.0, 0.0, 0.0),
    d=(0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996),
    alpha=(np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0),
)

# Position limits (rad): ±2π on every joint; the elbow is limited to ±π because the upper arm
# physically blocks it beyond that (UR5e manual; ROS description's joint_limits.yaml).
JOINT_UPPER: FloatArray = np.array([2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi])
JOINT_LOWER: FloatArray = -JOINT_UPPER
JOINT_VEL_LIMIT: FloatArray = np.full(6, MAX_JOINT_SPEED)  # rad/s, 180 deg/s on every joint
JOINT_TORQUE_LIMIT: FloatArray = np.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])  # N·m
# Upright "home" of the kinematic controller emulator and dry runs (rad): forearm horizontal, tool down.
HOME_Q: FloatArray = np.array([0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0])
IK_POS_TOL = 1e-6  # m, `ik_dls` convergence
IK_ROT_TOL = 1e-5  # rad

__all__ = [
    "HOME_Q",
    "IK_POS_TOL",
    "IK_ROT_TOL",
    "JOINT_LOWER",
    "JOINT_NAMES",
    "JOINT_TORQUE_LIMIT",
    "JOINT_UPPER",
    "JOINT_VEL_LIMIT",
    "UR5E_DH",
    "DHParameters",
    "dh_transform",
    "fk_dh",
    "fk_dh_frames",
    "ik_dls",
    "jacobian",
    "joint_limit_failure",
    "within_limits",
]


def _joint_vector(q: ArrayLike) -> FloatArray:
    arr = np.asarray(q, dtype=np.float64)
    if arr.shape != (6,):
        raise UsageError(
            f"q must be 6 joint angles in rad (order {', '.join(JOINT_NAMES)}), "
            f"got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise UsageError(f"q must contain finite angles in rad, got {arr.tolist()}")
    return arr


def dh_transform(theta: float, d: float, a: float, alpha: float) -> FloatArray:
    """``Rot_z(theta) Trans_z(d) Trans_x(a) Rot_x(alpha)`` as a 4×4 transform."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def fk_dh_frames(q: ArrayLike, dh: DHParameters = UR5E_DH) -> FloatArray:
    """All DH frames in the base frame: ``(7, 4, 4)``, index i is ``T_base_frame_i``
    (0 = base, 6 = flange)."""
    qv = _joint_vector(q)
    frames = np.empty((7, 4, 4))
    frames[0] = np.eye(4)
    for i in range(6):
        frames[i + 1] = frames[i] @ dh_transform(qv[i], dh.d[i], dh.a[i], dh.alpha[i])
    return frames


def fk_dh(q: ArrayLike, dh: DHParameters = UR5E_DH) -> FloatArray:
    """``T_base_flange`` (4×4, m) of joint angles ``q`` (rad) — what the controller reports as
    the TCP pose when the TCP offset is zero."""
    return fk_dh_frames(q, dh)[6]


def joint_limit_failure(q: FloatArray) -> MotionResult | None:
    """The typed failure of a joint target beyond UR's limits (`JOINT_LOWER` .. `JOINT_UPPER`,
    rad), or None when every joint is inside: the one check every arm (`SimArm`, `URArm`, the
    kinematic emulator) and the line planner make.

    :param q: joint angles (6,), rad.
    """
    if np.any(q < JOINT_LOWER) or np.any(q > JOINT_UPPER):
        return MotionResult.failed(MotionFailure.JOINT_LIMIT, f"target {np.round(q, 3).tolist()} beyond joint limits")
    return None


def within_limits(q: ArrayLike, margin: float = 0.0) -> bool:
    """True iff every joint is inside ``[JOINT_LOWER + margin, JOINT_UPPER - margin]`` (rad)."""
    qv = _joint_vector(q)
    if not np.isfinite(margin) or margin < 0.0:
        raise UsageError(f"margin must be a non-negative angle in rad, got {margin!r}")
    return bool(np.all(qv >= JOINT_LOWER + margin) and np.all(qv <= JOINT_UPPER - margin))


def jacobian(q: FloatArray, T_flange_tcp: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``T_base_tcp`` and the 6×6 geometric Jacobian ``[v; ω]`` of the TCP in the base frame."""
    frames = fk_dh_frames(q)
    T = frames[6] @ T_flange_tcp
    p = T[:3, 3]
    J = np.empty((6, 6))
    for i in range(6):
        z, o = frames[i][:3, 2], frames[i][:3, 3]
        J[:3, i] = np.cross(z, p - o)
        J[3:, i] = z
    return T, J


def ik_dls(T_target: FloatArray, q_seed: FloatArray, T_flange_tcp: FloatArray | None = None,
           iters: int = 60, damping: float = 1e-3) -> FloatArray | None:
    """Damped least squares from ``q_seed`` to the TCP pose ``T_target`` (base frame); None if
    it does not converge to ``IK_POS_TOL`` / ``IK_ROT_TOL`` or ends outside the joint limits."""
    T_tcp = np.eye(4) if T_flange_tcp is None else T_flange_tcp
    q = np.array(q_seed, dtype=np.float64)
    for _ in range(iters):
        T, J = jacobian(q, T_tcp)
        e_p = T_target[:3, 3] - T[:3, 3]
        e_r = T[:3, :3] @ matrix_to_rotvec(T[:3, :3].T @ T_target[:3, :3])
        if np.linalg.norm(e_p) < IK_POS_TOL and np.linalg.norm(e_r) < IK_ROT_TOL:
            inside = np.all(q >= JOINT_LOWER) and np.all(q <= JOINT_UPPER)
            return q if inside else None
        e = np.concatenate([e_p, e_r])
        q = q + J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(6), e)
    return None

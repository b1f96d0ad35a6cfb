"""The safety envelope: limits every arm command is checked against *before* it is sent.

Frames and units: positions in the robot base frame (= the twin's world frame), metres; the
table top is the plane ``z = table_z``. Speeds m/s (TCP) and rad/s (joints), accelerations
m/s² and rad/s².

What is checked:

* ``move_l``: speed and acceleration caps; both end points of the straight TCP line inside the
  workspace box and at least ``min_tcp_height`` above the table. The box is convex and the
  height limit a half-space, so the whole line is inside iff its end points are.
* ``move_j``: joint speed/accel caps and joint limits on the target; the TCP path of joint
  interpolation is not straight, so it is checked at ``path_samples`` points
  ``q(s) = q0 + s (q1 - q0)``, ``s`` in ``[0, 1]``, through the DH forward kinematics.

A refused command raises `EnvelopeViolation` (a `twin.robot.interface.MotionRejected`) whose message
names the limit, the value and the allowed range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.errors import UsageError
from twin.geometry.transforms import pose_to_T
from twin.robot.interface import FloatArray, MotionRejected
from twin.robot.ur_kinematics import JOINT_LOWER, JOINT_UPPER, fk_dh
from twin.sim.physics import TABLE_TOP_Z


class EnvelopeViolation(MotionRejected):
    """A command outside the safety envelope; nothing was sent."""


def _vec(value: object, n: int, name: str) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise EnvelopeViolation(f"{name} must be {n} finite numbers, got {value!r}")
    return arr


# m/s: the UR5e's TCP speed (datasheet "TCP speed up to 1 m/s", third-party copies: /work/shared/FACTS.md).
# `clutternav run --max-tcp-speed` accepts no cap above it (ur_rtde itself accepts up to 3 m/s).
UR5E_TCP_SPEED = 1.0


@dataclass(frozen=True)
class SafetyEnvelope:
    """Workspace box (base frame, m), TCP height above the table, speed/accel caps, joint
    limits. Defaults suit the ClutterNav cell: the pile near (0.5, 0) on the table."""

    workspace_min: tuple[float, float, float] = (-0.85, -0.85, TABLE_TOP_Z)
    workspace_max: tuple[float, float, float] = (0.85, 0.85, 0.9)
    table_z: float = TABLE_TOP_Z
    min_tcp_height: float = 0.01  # m above the table top
    max_tcp_speed: float = 0.5  # m/s
    max_tcp_accel: float = 2.0  # m/s^2
    max_joint_speed: float = 1.6  # rad/s
    max_joint_accel: float = 3.5  # rad/s^2
    joint_lower: tuple[float, ...] = tuple(JOINT_LOWER.tolist())
    joint_upper: tuple[float, ...] = tuple(JOINT_UPPER.tolist())
    path_samples: int = 21

    def __post_init__(self) -> None:
        lo, hi = np.asarray(self.workspace_min), np.asarray(self.workspace_max)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(lo < hi):
            raise UsageError("workspace_min must be below workspace_max on x, y and z (m)")
        if len(self.joint_lower) != 6 or len(self.joint_upper) != 6 or not np.all(
            np.asarray(self.joint_lower) < np.asarray(self.joint_upper)
        ):
            raise UsageError("joint_lower/joint_upper must be 6 angles (rad) with lower < upper")
        caps = (self.max_tcp_speed, self.max_tcp_accel, self.max_joint_speed,
                self.max_joint_accel)
        if min(caps) <= 0.0 or self.min_tcp_height < 0.0 or self.path_samples < 2:
            raise UsageError("speed/accel caps must be > 0, min_tcp_height >= 0 (m), "
                             "path_samples >= 2")

    # checks -----------------------------------------------------------------------------
    def check_move_l(self, pose: object, speed: float, accel: float,
                     start_pose: object | None = None) -> None:
        """Raise `EnvelopeViolation` unless a moveL to ``pose`` is inside the envelope."""
        target = _vec(pose, 6, "move_l pose [x, y, z, rx, ry, rz]")
        self._cap("TCP speed", speed, self.max_tcp_speed, "m/s")
        self._cap("TCP acceleration", accel, self.max_tcp_accel, "m/s^2")
        self.check_point(target[:3], "move_l target")
        if start_pose is not None:
            self.check_point(_vec(start_pose, 6, "start pose")[:3], "move_l start")

    def check_move_j(self, q: object, speed: float, accel: float,
                     start_q: object | None = None, T_flange_tcp: FloatArray | None = None
                     ) -> None:
        """Raise `EnvelopeViolation` unless a moveJ to ``q`` is inside the envelope."""
        q1 = _vec(q, 6, "move_j q")
        self._cap("joint speed", speed, self.max_joint_speed, "rad/s")
        self._cap("joint acceleration", accel, self.max_joint_accel, "rad/s^2")
        lo, hi = np.asarray(self.joint_lower), np.asarray(self.joint_upper)
        for i in range(6):
            if not lo[i] <= q1[i] <= hi[i]:
                raise EnvelopeViolation(
                    f"joint limit: joint {i} target {q1[i]:.4f} rad outside "
                    f"[{lo[i]:.4f}, {hi[i]:.4f}] rad")
        T_tcp = np.eye(4) if T_flange_tcp is None else T_flange_tcp
        q0 = q1 if start_q is None else _vec(start_q, 6, "start q")
        for s in np.linspace(0.0, 1.0, self.path_samples):
            p = (fk_dh(q0 + s * (q1 - q0)) @ T_tcp)[:3, 3]
            self.check_point(p, f"move_j TCP path at s={s:.2f}")

    def check_point(self, p: FloatArray, what: str) -> None:
        lo, hi = np.asarray(self.workspace_min), np.asarray(self.workspace_max)
        floor = self.table_z + self.min_tcp_height
        if p[2] < floor:
            raise EnvelopeViolation(
                f"minimum TCP height: {what} z = {p[2]:.4f} m is below table + "
                f"{self.min_tcp_height:.3f} m = {floor:.4f} m")
        for k, axis in enumerate("xyz"):
            if not lo[k] <= p[k] <= hi[k]:
                raise EnvelopeViolation(
                    f"workspace box: {what} {axis} = {p[k]:.4f} m outside "
                    f"[{lo[k]:.3f}, {hi[k]:.3f}] m")

    @staticmethod
    def _cap(name: str, value: float, cap: float, unit: str) -> None:
        if not np.isfinite(value) or not 0.0 < value <= cap:
            raise EnvelopeViolation(f"{name} cap: {value!r} {unit} not in (0, {cap}] {unit}")


def tcp_transform(tcp_offset: object) -> FloatArray:
    """``T_flange_tcp`` of a UR TCP offset pose (flange frame)."""
    return pose_to_T(_vec(tcp_offset, 6, "tcp_offset"))

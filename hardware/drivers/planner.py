"""`TwinPlanner`: the hardware arm plans with the twin's own planner, on the twin's own model.

One IK for sim and real: `hardware.drivers.ur_arm.URArm` (dry run and real run alike) plans every
``move_l`` / guarded line with `twin.robot.sim_arm.plan_line` — mink differential IK of `twin.robot.ik.ArmIK`
on the model `SimArm` uses (the UR5e + rigid 3F, the cell's joint limits, the scene's objects as
obstacles at their current poses, less the one being picked); a ``move_j`` is interpolated in
joint space, as `SimArm.move_j`, with no IK at all. The controller's ``getInverseKinematics`` is
only a cross-check of the planned end joints (`URArm` records the difference).

Frames: poses are UR poses ``[x, y, z, rx, ry, rz]`` of the *URArm's* TCP in the robot base
frame (= the twin's world frame), m and rad. The model's TCP is the gripper's ``tcp`` site; a
URArm TCP offset different from the twin's is converted: ``T_site = T_tcp · T_flange_tcp⁻¹ ·
T_flange_site``, with ``T_flange_site`` measured on the model (DH flange, as `hardware.commands.
run` measures the twin's TCP offset).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from twin.geometry.transforms import pose_to_T
from twin.robot.ik import ArmIK
from twin.robot.interface import FloatArray, MotionResult
from twin.robot.sim_arm import Plan, plan_line
from twin.robot.ur_kinematics import fk_dh
from twin.sim.compose import ObjectSpec

Obstacles = Callable[[], dict[str, tuple[FloatArray, FloatArray]]]


class TwinPlanner:
    """Plans for `URArm`; ``obstacles`` returns the current object poses (name -> (pos, quat)),
    ``ignore`` the objects that are not obstacles (the one being picked)."""

    def __init__(self, objects: list[ObjectSpec], home_q: FloatArray, obstacles: Obstacles | None = None,
                 ignore: Callable[[], set[str]] | None = None, control_dt: float = 0.02,
                 line_tol: float = 0.002, goal_tol: float = 0.001) -> None:
        self.ik = ArmIK(objects, np.asarray(home_q, float))
        self.obstacles = obstacles or (lambda: {})
        self.ignore = ignore or (lambda: set())
        self.control_dt, self.line_tol, self.goal_tol = control_dt, line_tol, goal_tol
        q = self.ik.home_q
        self.T_flange_site = np.linalg.inv(fk_dh(q)) @ self.ik.tcp(q)

    @classmethod
    def from_rig(cls, rig: object) -> TwinPlanner:
        """The planner of a twin `Rig`: its objects, its home, its scene's live object poses and
        its arm's ``ignore`` set (shared with the twin's prediction)."""
        scene, arm = rig.scene, rig.arm  # type: ignore[attr-defined]
        return cls(list(scene.specs.values()), arm.ik.home_q,
                   lambda: {n: (scene.pos(n), scene.quat(n)) for n in scene.present},
                   lambda: set(arm.ignore), arm.control_dt, arm.line_tol, arm.goal_tol)

    def to_model(self, pose: FloatArray, T_flange_tcp: FloatArray) -> FloatArray:
        """The model's TCP-site target for a URArm TCP ``pose``."""
        return pose_to_T(np.asarray(pose, float)) @ np.linalg.inv(T_flange_tcp) @ self.T_flange_site

    def plan_l(self, q0: FloatArray, pose: FloatArray, speed: float, accel: float,
               T_flange_tcp: FloatArray) -> Plan | MotionResult:
        """A straight TCP line from joints ``q0`` to ``pose`` (see `twin.robot.sim_arm.plan_line`)."""
        return plan_line(self.ik, np.asarray(q0, float), self.obstacles(), self.ignore(),
                         self.to_model(pose, T_flange_tcp), speed, accel, self.control_dt, self.line_tol,
                         self.goal_tol)

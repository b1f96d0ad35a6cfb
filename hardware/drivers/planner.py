"""`TwinPlanner`: the hardware arm plans with the twin's own planner, around what the robot sees.

One IK for sim and real: `hardware.drivers.ur_arm.URArm` (dry run and real run alike) plans every
``move_l`` / guarded line with `twin.robot.sim_arm.plan_line` — mink differential IK of
`twin.robot.ik.ArmIK` on the model `SimArm` uses (the UR5e + rigid 3F, the cell's joint limits,
the fixed cell geometry: table, bin); a ``move_j`` is interpolated in joint space, as
`SimArm.move_j`, with no IK at all. The controller's ``getInverseKinematics`` is only a
cross-check of the planned end joints (`URArm` records the difference).

Obstacles: ``obstacle_boxes`` — the boxes the policy saw (perceived boxes in perception mode and
on a real cell, the observed true boxes in truth mode on the emulated cell), set by the episode
for each removal, less ``ignore`` (the object being picked) — in the IK model's box slots
(`for_cell`: `twin.robot.ik.OBSTACLE_SLOTS` of them). A set the planner cannot take (more boxes
than slots, a malformed box, the arm already inside one) is refused with `MotionRejected`
before anything is sent. ``from_rig`` plans around a twin's live object poses instead (the
twin's own planner; `tests/test_one_ik.py`).

Frames: poses are UR poses ``[x, y, z, rx, ry, rz]`` of the *URArm's* TCP in the robot base
frame (= the twin's world frame), m and rad. The model's TCP is the gripper's ``tcp`` site; a
URArm TCP offset different from the twin's is converted: ``T_site = T_tcp · T_flange_tcp⁻¹ ·
T_flange_site``, with ``T_flange_site`` measured on the model (DH flange, as `hardware.commands.
run` measures the twin's TCP offset).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from twin.geometry.box import Box
from twin.geometry.transforms import pose_to_T
from twin.robot.ik import OBSTACLE_SLOTS, ArmIK
from twin.robot.interface import FloatArray, MotionResult
from twin.robot.sim_arm import Plan, plan_line
from twin.robot.ur_kinematics import fk_dh
from twin.sim.compose import ObjectSpec

Obstacles = Callable[[], dict[str, tuple[FloatArray, FloatArray]]]


class TwinPlanner:
    """Plans for `URArm`: around ``obstacle_boxes`` when set, else around the poses
    ``obstacles()`` returns (name -> (pos, quat); none by default), less ``ignore``."""

    def __init__(self, objects: list[ObjectSpec], home_q: FloatArray, obstacles: Obstacles | None = None,
                 ignore: Callable[[], set[str]] | None = None, control_dt: float = 0.02,
                 line_tol: float = 0.002, goal_tol: float = 0.001, box_slots: int = 0) -> None:
        self.ik = ArmIK(objects, np.asarray(home_q, float), box_slots=box_slots)
        self.obstacles = obstacles or (lambda: {})
        self._ignore = ignore or (lambda: set())
        self.obstacle_boxes: list[Box] | None = None  # the boxes the policy saw; None: ``obstacles()``
        self.ignored: set[str] = set()  # names in ``obstacle_boxes`` that are not obstacles
        self.control_dt, self.line_tol, self.goal_tol = control_dt, line_tol, goal_tol
        q = self.ik.home_q
        self.T_flange_site = np.linalg.inv(fk_dh(q)) @ self.ik.tcp(q)

    @classmethod
    def for_cell(cls, home_q: FloatArray, slots: int = OBSTACLE_SLOTS) -> TwinPlanner:
        """The planner of a cell known only by what the robot sees: the fixed cell geometry and
        ``slots`` box slots for the observed boxes (`set_boxes`)."""
        return cls([], home_q, box_slots=slots)

    @classmethod
    def from_rig(cls, rig: object) -> TwinPlanner:
        """The planner of a twin `Rig`: its objects, its home, its scene's live object poses and
        its arm's ``ignore`` set — the twin's own planner, for comparing with `SimArm`."""
        scene, arm = rig.scene, rig.arm  # type: ignore[attr-defined]
        return cls(list(scene.specs.values()), arm.ik.home_q,
                   lambda: {n: (scene.pos(n), scene.quat(n)) for n in scene.present},
                   lambda: set(arm.ignore), arm.control_dt, arm.line_tol, arm.goal_tol)

    def set_boxes(self, boxes: list[Box] | None, q: FloatArray | None = None) -> None:
        """Plan around ``boxes`` from now on (None: back to ``obstacles()``); with the arm's present
        joints ``q`` the set is checked at once (`MotionRejected` if the arm is inside a box, if
        there are more boxes than slots, or a box is malformed)."""
        self.obstacle_boxes = None if boxes is None else list(boxes)
        if boxes is not None and q is not None:
            self.ik.set_obstacle_boxes(self.obstacle_boxes or [], self.ignored)
            self.ik.check_start(np.asarray(q, float))

    def _apply(self) -> dict[str, tuple[FloatArray, FloatArray]] | None:
        """Put the current obstacles into the IK model (boxes), or return the poses to plan around."""
        if self.obstacle_boxes is not None:
            self.ik.set_obstacle_boxes(self.obstacle_boxes, self.ignored)
            return None
        return self.obstacles()

    def inside(self, q: FloatArray) -> bool:
        """Whether the arm at joints ``q`` is inside one of the current obstacles
        (`twin.robot.ik.ArmIK.inside`)."""
        poses = self._apply()
        if poses is not None:
            self.ik.set_obstacles(poses, self.ignored | self._ignore())
        return self.ik.inside(np.asarray(q, float))

    def to_model(self, pose: FloatArray, T_flange_tcp: FloatArray) -> FloatArray:
        """The model's TCP-site target for a URArm TCP ``pose``."""
        return pose_to_T(np.asarray(pose, float)) @ np.linalg.inv(T_flange_tcp) @ self.T_flange_site

    def plan_l(self, q0: FloatArray, pose: FloatArray, speed: float, accel: float,
               T_flange_tcp: FloatArray) -> Plan | MotionResult:
        """A straight TCP line from joints ``q0`` to ``pose`` (see `twin.robot.sim_arm.plan_line`)."""
        poses = self._apply()
        return plan_line(self.ik, np.asarray(q0, float), poses, self.ignored | self._ignore(),
                         self.to_model(pose, T_flange_tcp), speed, accel, self.control_dt, self.line_tol,
                         self.goal_tol)

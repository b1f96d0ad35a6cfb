"""Guarded straight-line motion on the twin: UR's ``moveUntilContact``, with a force threshold.

`guarded_line` plans the straight TCP line to the goal exactly as ``move_l`` does (the same IK
plan, refused before anything moves when it cannot be followed), then plays it to the servos
one physics step at a time while it watches the external force on the tool
(`twin.robot.contact.external_force`). With d̂ the unit direction of the line:

* a *contact episode* starts when the resisting force ``−F·d̂`` first exceeds ``floor`` (a
  fraction of the threshold) and ends if it falls back below it; the TCP pose at its start is
  the point of first contact;
* when the resisting force reaches ``force`` (N) the motion stops: the servos hold the measured
  joints, then the arm moves back along the line to the point of first contact (as UR's
  ``moveUntilContact`` returns to where contact began), so pushing stops within a few mm of it.

The result says how the move ended (`twin.robot.interface.Guarded`, the same four outcomes as the
real driver's): ``CONTACT`` (the force reached, backed off to first contact), ``ARRIVED`` (the goal
reached without it), ``HELD_UP`` (the servos could not bring the TCP to the goal and the force
never reached the threshold — a link resting on something, or the arm unable to push harder;
failure ``COLLISION``, the arm holds where it is) and ``BACKOFF_FAILED`` (the force reached, but the
line back to first contact was refused or blocked, or the arm is inside an obstacle of the set
it plans with — something the planner knows of lies where the arm is, and backing off would drag
it; the back-off's failure, or ``COLLISION``). A line the planner
refuses returns that refusal (nothing moved, no outcome).
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from twin.geometry.transforms import pose_to_T
from twin.robot.contact import external_force, resisting
from twin.robot.interface import Guarded, MotionFailure, MotionResult, check_contact_force
from twin.sim.scene import Scene

FLOOR_SHARE = 0.15  # of the threshold: below this resisting force a contact episode ends
MIN_FLOOR_N = 0.5


class GuardedArm(Protocol):
    """What `guarded_line` needs of the arm it drives: `twin.robot.sim_arm.SimArm` provides it.
    A plan is whatever ``plan_line`` returns when it does not refuse (it has ``duration``, s)."""

    scene: Scene
    tool: Any  # the geoms whose contacts load the TCP
    settle_max_s: float

    def plan_line(self, T_goal: np.ndarray, speed: float, accel: float) -> Any: ...
    def begin(self, plan: Any) -> None: ...
    def end(self, plan: Any) -> None: ...
    def execute(self, plan: Any, T_goal: np.ndarray) -> MotionResult: ...
    def finish(self, T_goal: np.ndarray, t_start: float) -> MotionResult: ...
    def hold(self) -> None: ...
    def inside_obstacles(self) -> bool: ...
    def converged(self, T_goal: np.ndarray) -> bool: ...
    def T_base_tcp(self) -> np.ndarray: ...
    def actual_tcp_pose(self) -> np.ndarray: ...
    def move_l(self, pose: Any, speed: float = ..., accel: float = ...) -> MotionResult: ...


def guarded_line(arm: GuardedArm, pose: np.ndarray, speed: float, accel: float, force: float,
                 plan: Any = None) -> MotionResult:
    """See the module docstring; ``pose`` is UR's ``[x, y, z, rx, ry, rz]`` in the base frame;
    ``plan``: the line's plan when the caller made it already (the emulator plans outside its
    physics lock), else the arm plans it."""
    check_contact_force(force)
    T_goal = pose_to_T(pose)
    if plan is None:
        plan = arm.plan_line(T_goal, speed, accel)
    if isinstance(plan, MotionResult):
        return plan
    sc = arm.scene
    start = arm.T_base_tcp()[:3, 3]
    d = T_goal[:3, 3] - start
    if np.linalg.norm(d) < 1e-9:
        res = arm.execute(plan, T_goal)
        return MotionResult.guarded_end(Guarded.ARRIVED if res.ok else Guarded.HELD_UP, res.duration_s,
                                        res.message, res.failure)
    d_hat = d / np.linalg.norm(d)
    floor = max(FLOOR_SHARE * force, MIN_FLOOR_N)
    t_start = sc.time
    arm.begin(plan)
    first: np.ndarray | None = None
    peak = 0.0
    steps = int(np.ceil(plan.duration / sc.model.opt.timestep)) + int(arm.settle_max_s / sc.model.opt.timestep)
    for _ in range(steps):
        sc.step(1)
        f = resisting(external_force(sc.model, sc.data, arm.tool), d_hat)
        peak = max(peak, f)
        if f > floor:
            if first is None:
                first = arm.actual_tcp_pose()
        else:
            first = None
        if f >= force:
            arm.hold()
            if arm.inside_obstacles():  # the obstacle set puts something where the arm is: do not drag it
                travelled = float((arm.T_base_tcp()[:3, 3] - start) @ d_hat)
                msg = f"contact at {travelled * 1000:.1f} mm of {np.linalg.norm(d) * 1000:.1f} mm ({peak:.1f} N)"
                return MotionResult.guarded_end(Guarded.BACKOFF_FAILED, sc.time - t_start,
                                                f"{msg}; back-off refused: the arm is inside an obstacle",
                                                MotionFailure.COLLISION)
            back = first if first is not None else arm.actual_tcp_pose()
            res = arm.move_l(back, min(speed, 0.05), accel)
            travelled = float((arm.T_base_tcp()[:3, 3] - start) @ d_hat)
            msg = f"contact at {travelled * 1000:.1f} mm of {np.linalg.norm(d) * 1000:.1f} mm ({peak:.1f} N)"
            if res.ok:
                return MotionResult.guarded_end(Guarded.CONTACT, sc.time - t_start, msg)
            return MotionResult.guarded_end(Guarded.BACKOFF_FAILED, sc.time - t_start,
                                            f"{msg}; back-off: {res.message}", res.failure)
        if sc.time - t_start >= plan.duration and arm.converged(T_goal):
            break
    arm.end(plan)
    res = arm.finish(T_goal, t_start)
    if res.ok:
        return MotionResult.guarded_end(Guarded.ARRIVED, res.duration_s)
    arm.hold()  # held up short of the goal below the threshold: the arm stays where it is
    return MotionResult.guarded_end(Guarded.HELD_UP, res.duration_s, f"held up: {res.message} (resisting {peak:.1f} N)",
                                    res.failure)

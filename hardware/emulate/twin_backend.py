"""The twin behind the emulated controller: real-time pacing and the arm backend.

One lock guards the twin's `MjData`. Exactly one thread steps the physics at a time: the idle
physics thread of `hardware.emulate.twin_server.TwinServer` while no motion runs, or the thread running
a blocking `SimArm` motion. Both step through `Scene.step`, whose last controller is a `Pacer`:

* it keeps simulated time ``t`` on ``t ≈ t0 + factor · (wall − wall0)`` by sleeping when the
  physics runs ahead (and re-anchoring when it lags by more than ``max_lag_s``, e.g. after
  planning), so a motion advances at ``factor`` × real time and the RTDE stream shows it;
* it *releases the lock while it sleeps*, so the controller's state sampler (500 Hz) and the
  Modbus server read consistent state between physics steps;
* after every sleep it runs the stepping thread's check, which may raise: `Yield` stops the
  idle thread's steps when a motion wants the physics; `Interrupted` ends a motion after
  ``stop()`` (the arm then holds its last commanded joints).

`TwinArm` wraps `SimArm` as the controller's `twin.robot.interface.Arm` backend, as a UR controller
behaves: a motion the twin finds blocked (`MotionFailure.COLLISION`, planned or met) raises
the controller's protective stop through ``on_collision``. The object the TCP is in or heading
into (box + ``GRASP_MARGIN`` containing the current or goal TCP) is not an obstacle for the
planner — the in-process skill ignores the object it grasps the same way.
Fault injection: ``lose_object_at_next_lift`` deletes the held object when a lift starts.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import mujoco
import numpy as np

from twin.geometry.box import Box
from twin.geometry.transforms import pose_to_T
from twin.robot.interface import (
    FloatArray,
    MotionFailure,
    MotionResult,
    check_contact_force,
    check_pose,
    check_speed,
)
from twin.robot.sim_arm import Plan, SimArm, plan_line
from twin.robot.sim_gripper import SimGripper
from twin.sim.scene import Scene

GRASP_MARGIN = 0.015  # m around an object's box that counts as "inside"
LIFT_MIN = 0.05  # m of upward TCP travel that makes a move_l a lift
PUBLISH_S = 0.001  # s of wall time between two published state samples (the sampler reads at 2 ms)


class StateSample(NamedTuple):
    """The arm's state at one physics step: joints, joint velocities, commanded joints (rad,
    rad/s), TCP pose (UR pose, base frame), TCP wrench (N, base frame) and TCP speed (linear
    m/s, angular rad/s, base frame)."""

    q: FloatArray
    qd: FloatArray
    target_q: FloatArray
    tcp_pose: FloatArray
    tcp_force: FloatArray
    tcp_speed: FloatArray


def site_pose(xpos: FloatArray, xmat: FloatArray) -> FloatArray:
    """UR pose ``[x, y, z, rx, ry, rz]`` of a MuJoCo site (its ``site_xpos``, ``site_xmat``): the
    rotation vector of the unit quaternion ``(w ≥ 0, v)``, ``θ = 2 atan2(|v|, w)`` in [0, π] — as
    `twin.geometry.transforms.T_to_pose`, without its input checks (a physics step's matrix is a
    rotation), so it can run at every step."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.asarray(xmat, float).reshape(9))
    if q[0] < 0.0:
        q = -q
    s = float(np.linalg.norm(q[1:]))
    rv = q[1:] * (2.0 * np.arctan2(s, q[0]) / s if s > 1e-12 else 2.0)
    return np.concatenate([np.asarray(xpos, float), rv])


class Yield(Exception):
    """Raised in the idle physics thread when a motion wants the physics."""


class Interrupted(Exception):
    """Raised in a motion's thread after ``stop()``."""


class Pacer:
    """Scene controller: real-time pacing, lock hand-over and per-thread checks (see module)."""

    def __init__(self, scene: Scene, lock: threading.Lock, factor: float = 1.0,
                 max_lag_s: float = 0.05) -> None:
        self.scene, self.lock, self.factor, self.max_lag_s = scene, lock, factor, max_lag_s
        self.checks: dict[int, Callable[[], None]] = {}  # thread id -> check after each sleep
        self.anchor()

    def anchor(self) -> None:
        self._wall0, self._sim0 = time.perf_counter(), self.scene.time

    def __call__(self, t: float) -> None:
        check = self.checks.get(threading.get_ident())
        if check is None:  # set-up code stepping without pacing
            return
        ahead = t - (self._sim0 + (time.perf_counter() - self._wall0) * self.factor)
        if ahead < -self.max_lag_s:
            self.anchor()
        elif ahead > 0.0005:
            self.lock.release()
            try:
                time.sleep(ahead / self.factor)
            finally:
                self.lock.acquire()
        check()


def contains(box: Box, p: FloatArray, margin: float) -> bool:
    """Whether base-frame point ``p`` lies in ``box`` grown by ``margin`` (m) on every side."""
    w, x, y, z = box.quat
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    local = R.T @ (np.asarray(p) - box.pos)
    return bool(np.all(np.abs(local) <= box.size / 2 + margin))


class TwinArm:
    """`SimArm` as the emulated controller's arm (implements `twin.robot.interface.Arm`)."""

    def __init__(self, arm: SimArm, gripper: SimGripper, lock: threading.Lock, pacer: Pacer) -> None:
        self.sim, self.gripper, self.lock, self.pacer = arm, gripper, lock, pacer
        self.scene: Scene = arm.scene
        self.active = threading.Event()  # a motion owns the physics
        self._stop = threading.Event()
        self.on_collision: Callable[[str], None] | None = None  # gets the motion's message
        self.lose_object_at_next_lift = False
        self.lost: list[str] = []  # objects deleted by the fault injection
        # fault injection tied to progress, not to wall time: (motions still to start, call) pairs; the call
        # runs as the motion it counts down to starts (before it takes the physics)
        self.at_motion: list[tuple[int, Callable[[], None]]] = []
        self._published_at = -1.0
        self.published = self._sample()
        self.scene.controllers.append(self.publish)

    # state (callers hold the lock, except `state_sample`) -------------------------------------
    def _sample(self) -> StateSample:
        m, d, site = self.scene.model, self.scene.data, self.sim._site
        vel = np.zeros(6)  # MuJoCo: angular then linear, world (= base) frame
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, site, vel, 0)
        return StateSample(self.sim.actual_q(), self.actual_qd(), self.sim.q_cmd.copy(),
                           site_pose(d.site_xpos[site], d.site_xmat[site]), self.sim.actual_tcp_force(),
                           np.concatenate([vel[3:], vel[:3]]))

    def publish(self, t: float = 0.0) -> None:
        """Scene controller (the stepping thread, lock held): publish the state now, at most
        every `PUBLISH_S` of wall time."""
        now = time.perf_counter()
        if now - self._published_at >= PUBLISH_S:
            self._published_at = now
            self.published = self._sample()

    def state_sample(self) -> StateSample:
        """The last published state: read by the controller's sampler without the lock."""
        return self.published

    def actual_q(self) -> FloatArray:
        return self.sim.actual_q()

    def actual_qd(self) -> FloatArray:
        return self.scene.data.qvel[self.scene.arm_dofadr].copy()

    def target_q(self) -> FloatArray:
        """The commanded joints (the plan, before the robot's servo): RTDE's ``target_q``."""
        return self.sim.q_cmd.copy()

    def actual_tcp_pose(self) -> FloatArray:
        return self.sim.actual_tcp_pose()

    def actual_tcp_force(self) -> FloatArray:
        """The contact wrench on the gripper (N, base frame), the controller's TCP force."""
        return self.sim.actual_tcp_force()

    def stop(self) -> None:
        self._stop.set()

    # motions --------------------------------------------------------------------------------
    def move_j(self, q: FloatArray | list[float], speed: float = 1.05, accel: float = 1.4) -> MotionResult:
        return self._run(lambda _: self.sim.move_j(q, speed, accel), None)

    def move_l(self, pose: FloatArray | list[float], speed: float = 0.25, accel: float = 1.2) -> MotionResult:
        T_goal = pose_to_T(check_pose(pose, "move_l"))
        check_speed(speed, accel, joint_space=False)
        return self._run(lambda plan: self.sim.execute(plan, T_goal), T_goal[:3, 3], (T_goal, speed, accel))

    def move_until_contact(self, pose: FloatArray | list[float], speed: float = 0.25, accel: float = 1.2,
                           force: float = 15.0) -> MotionResult:
        from twin.robot.guarded import guarded_line

        p = check_pose(pose, "move_until_contact")
        check_speed(speed, accel, joint_space=False)
        check_contact_force(force)
        T_goal = pose_to_T(p)
        return self._run(lambda plan: guarded_line(self.sim, p, speed, accel, force, plan=plan), T_goal[:3, 3],
                         (T_goal, speed, accel))

    def _grasped(self, goal: FloatArray | None) -> set[str]:
        tcp = self.sim.T_base_tcp()[:3, 3]
        points = [tcp] if goal is None else [tcp, goal]
        return {b.name for b in self.scene.true_boxes() if any(contains(b, p, GRASP_MARGIN) for p in points)}

    def _plan_unlocked(self, T_goal: FloatArray, speed: float, accel: float) -> Plan | MotionResult:
        """A line's plan made outside the physics lock: the start joints and the obstacles (the
        cell's objects but the one in or ahead of the gripper) are read under it, then the IK runs
        without it while the idle physics keeps the cell running and the arm holds still."""
        with self.lock:
            held = self._grasped(T_goal[:3, 3])
            poses = {n: (self.scene.pos(n), self.scene.quat(n)) for n in self.scene.present if n not in held}
            q0 = self.sim.q_cmd.copy()
        sim = self.sim
        return plan_line(sim.ik, q0, poses, held, T_goal, speed, accel, sim.control_dt, sim.line_tol, sim.goal_tol)

    def _run(self, motion: Callable[[Any], MotionResult], goal: FloatArray | None,
             line: tuple[FloatArray, float, float] | None = None) -> MotionResult:
        """Run ``motion`` (given the line's plan, made first without the lock, when ``line`` is
        ``(T_goal, speed, accel)``) owning the physics; a planned or met collision raises the
        controller's protective stop (``on_collision``)."""
        self._stop.clear()
        self._count_down_motion()
        t0 = time.perf_counter()
        plan: Any = self._plan_unlocked(*line) if line is not None else None
        if isinstance(plan, MotionResult):  # refused by the planner: nothing moves
            result = plan
        else:
            result = self._own_physics(lambda: motion(plan), goal, t0)
        if result.failure == MotionFailure.COLLISION and self.on_collision is not None:
            self.on_collision(result.message)
        return result

    def _own_physics(self, motion: Callable[[], MotionResult], goal: FloatArray | None, t0: float) -> MotionResult:
        self.active.set()
        me = threading.get_ident()
        try:
            with self.lock:
                self.pacer.anchor()
                self.pacer.checks[me] = self._check
                try:
                    held = self._grasped(goal)
                    self.sim.ignore = held
                    self._maybe_lose(held, goal)
                    return motion()
                except Interrupted:
                    self.sim.stop()
                    return MotionResult.failed(MotionFailure.STOPPED, "stopped", time.perf_counter() - t0)
                finally:
                    self.sim.ignore = set()
                    self.pacer.checks.pop(me, None)
        finally:
            self.active.clear()

    def _count_down_motion(self) -> None:
        due = [call for n, call in self.at_motion if n <= 1]
        self.at_motion = [(n - 1, call) for n, call in self.at_motion if n > 1]
        for call in due:
            call()

    def _check(self) -> None:
        if self._stop.is_set():
            raise Interrupted

    def _maybe_lose(self, held: set[str], goal: FloatArray | None) -> None:
        if not self.lose_object_at_next_lift or goal is None:
            return
        tcp = self.sim.T_base_tcp()[:3, 3]
        if goal[2] - tcp[2] < LIFT_MIN or not held or not self.gripper.status().object_held:
            return
        self.lose_object_at_next_lift = False
        for name in sorted(held):
            self.scene.delete(name)
            self.lost.append(name)

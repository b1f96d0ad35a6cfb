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

import numpy as np

from twin.geometry.box import Box
from twin.geometry.transforms import pose_to_T
from twin.robot.interface import FloatArray, MotionFailure, MotionResult
from twin.robot.sim_arm import SimArm
from twin.robot.sim_gripper import SimGripper
from twin.sim.scene import Scene

GRASP_MARGIN = 0.015  # m around an object's box that counts as "inside"
LIFT_MIN = 0.05  # m of upward TCP travel that makes a move_l a lift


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

    # state (callers hold the lock) ---------------------------------------------------------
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
        return self._run(lambda: self.sim.move_j(q, speed, accel), None)

    def move_l(self, pose: FloatArray | list[float], speed: float = 0.25, accel: float = 1.2) -> MotionResult:
        goal = pose_to_T(np.asarray(pose, float))[:3, 3]
        return self._run(lambda: self.sim.move_l(pose, speed, accel), goal)

    def move_until_contact(self, pose: FloatArray | list[float], speed: float = 0.25, accel: float = 1.2,
                           force: float = 15.0) -> MotionResult:
        goal = pose_to_T(np.asarray(pose, float))[:3, 3]
        return self._run(lambda: self.sim.move_until_contact(pose, speed, accel, force), goal)

    def _grasped(self, goal: FloatArray | None) -> set[str]:
        tcp = self.sim.T_base_tcp()[:3, 3]
        points = [tcp] if goal is None else [tcp, goal]
        return {b.name for b in self.scene.true_boxes() if any(contains(b, p, GRASP_MARGIN) for p in points)}

    def _run(self, motion: Callable[[], MotionResult], goal: FloatArray | None) -> MotionResult:
        self._stop.clear()
        self._count_down_motion()
        self.active.set()
        t0 = time.perf_counter()
        me = threading.get_ident()
        try:
            with self.lock:
                self.pacer.anchor()
                self.pacer.checks[me] = self._check
                try:
                    held = self._grasped(goal)
                    self.sim.ignore = held
                    self._maybe_lose(held, goal)
                    result = motion()
                except Interrupted:
                    self.sim.stop()
                    result = MotionResult.failed(MotionFailure.STOPPED, "stopped", time.perf_counter() - t0)
                finally:
                    self.sim.ignore = set()
                    self.pacer.checks.pop(me, None)
        finally:
            self.active.clear()
        if result.failure == MotionFailure.COLLISION and self.on_collision is not None:
            self.on_collision(result.message)
        return result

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

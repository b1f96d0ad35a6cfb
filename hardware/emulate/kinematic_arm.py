"""A kinematic UR5e, advancing in real time: the emulator's stand-in for the physical arm.

Implements `twin.robot.interface.Arm` without dynamics — what a UR controller's trajectory generator
does when nothing gets in the way:

* ``move_j``: joint-space trapezoid. The joint with the largest displacement ``D`` sets the
  duration (``T = D/v + v/a`` when ``D > v²/a``, else the triangle ``T = 2 sqrt(D/a)``); all
  joints follow the same normalised profile ``s(t)`` in ``[0, 1]``, so they start and stop
  together (``q(t) = q0 + s(t) (q1 - q0)``).
* ``move_l``: the TCP moves on the straight line ``p0 -> p1`` (base frame, m) with the same
  trapezoid on the path length (speed ``v`` m/s, accel ``a`` m/s²); the orientation is slerped
  along ``s``. A pure rotation uses the angle as path length (rad, rad/s). Joint angles come
  from damped least squares on the DH Jacobian, ``dq = J^T (J J^T + λ² I)^-1 e``, seeded with
  the previous tick's solution, so the elbow/wrist branch never flips mid-line.
* ``stop``: decelerates along the current path at ``stop_decel`` (path units/s²) and returns
  `MotionFailure.STOPPED` from the interrupted motion.

Servo (``servo``, `ServoParams`; default ideal): the trajectory above is the controller's
*target* ``q_t``; the joints follow it through a command latency ``L`` (s) and a first-order
position servo per joint of bandwidth ``ω_j = 2π f_j`` (rad/s): ``q̇_a = ω (q_t(t − L) − q_a)``,
integrated exactly per tick. A motion ends when the target has arrived and the joints are within
``SETTLE_TOL`` of it (or ``SETTLE_MAX_S`` later). Known truth for `hardware.episode.identify`.

Time runs at ``time_scale`` × wall clock (1.0: real time). State reads are lock-free (each
tick swaps in a new array); pass the controller's ``lock`` to serialise writes with its reads.
The TCP is the flange composed with ``tcp_offset`` (UR pose, flange frame).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np

from twin.errors import UsageError
from twin.geometry.transforms import T_to_pose, matrix_to_rotvec, pose_to_T, rotvec_to_matrix
from twin.robot.interface import (
    DEFAULT_CONTACT_FORCE,
    DEFAULT_JOINT_ACCEL,
    DEFAULT_JOINT_SPEED,
    DEFAULT_TOOL_ACCEL,
    DEFAULT_TOOL_SPEED,
    FloatArray,
    Guarded,
    MotionFailure,
    MotionResult,
    check_contact_force,
    check_joints,
    check_pose,
    check_speed,
)
from twin.robot.profiles import trapezoid
from twin.robot.servo import ServoParams as ServoParams  # re-exported: the emulator's injected truth
from twin.robot.ur_kinematics import HOME_Q, fk_dh_frames, ik_dls, joint_limit_failure

SETTLE_TOL, SETTLE_MAX_S = 1e-5, 2.0  # rad, s: the servo's convergence at the end of a motion


class KinematicArmEmulator:
    """A UR5e without dynamics, named an emulator: it moves exactly as commanded."""

    def __init__(
        self,
        q0: FloatArray | list[float] | None = None,
        lock: threading.RLock | None = None,
        tick_s: float = 0.002,
        time_scale: float = 1.0,
        stop_decel: float = 4.0,
        servo: ServoParams | None = None,
    ) -> None:
        if tick_s <= 0.0 or time_scale <= 0.0 or stop_decel <= 0.0:
            raise UsageError("tick_s, time_scale and stop_decel must be positive")
        self._q = np.array(HOME_Q if q0 is None else q0, dtype=np.float64)
        if self._q.shape != (6,):
            raise UsageError(f"q0 must be 6 joint angles (rad), got shape {self._q.shape}")
        self._qd = np.zeros(6)
        self._qt = self._q.copy()  # the trajectory generator's target (= actual when ideal)
        self.servo = servo or ServoParams()
        self._history: list[tuple[float, FloatArray]] = []  # (motion clock s, target) for the latency
        self._clock = self._t_change = 0.0  # s: motion clock, when the target last changed
        self._lock = lock or threading.RLock()
        self.tick_s, self.time_scale, self.stop_decel = tick_s, time_scale, stop_decel
        self.T_flange_tcp = np.eye(4)
        self._stop = threading.Event()

    # state ------------------------------------------------------------------------------
    def actual_q(self) -> FloatArray:
        return self._q.copy()

    def actual_qd(self) -> FloatArray:
        return self._qd.copy()

    def target_q(self) -> FloatArray:
        """The trajectory generator's joint target (rad), RTDE's ``target_q``."""
        return self._qt.copy()

    def actual_tcp_pose(self) -> FloatArray:
        return T_to_pose(fk_dh_frames(self._q)[6] @ self.T_flange_tcp)

    def set_tcp(self, tcp_offset: FloatArray | list[float]) -> None:
        """TCP pose in the flange frame (UR pose), as ``set_tcp`` on the controller."""
        self.T_flange_tcp = pose_to_T(tcp_offset)

    def stop(self) -> None:
        self._stop.set()

    # motions ----------------------------------------------------------------------------
    def move_j(
        self,
        q: FloatArray | list[float],
        speed: float = DEFAULT_JOINT_SPEED,
        accel: float = DEFAULT_JOINT_ACCEL,
    ) -> MotionResult:
        q1 = check_joints(q, "move_j")
        check_speed(speed, accel, joint_space=True)
        if (beyond := joint_limit_failure(q1)) is not None:
            return beyond
        q0 = self._qt.copy()
        delta = q1 - q0
        span = float(np.max(np.abs(delta)))
        prof = trapezoid(span, speed, accel)
        total, x = prof.duration, prof.s
        return self._run(total, x, span, lambda s: q0 + (s / span) * delta if span else q0)

    def move_l(
        self,
        pose: FloatArray | list[float],
        speed: float = DEFAULT_TOOL_SPEED,
        accel: float = DEFAULT_TOOL_ACCEL,
    ) -> MotionResult:
        T1 = pose_to_T(check_pose(pose, "move_l"))
        check_speed(speed, accel, joint_space=False)
        T0 = fk_dh_frames(self._qt)[6] @ self.T_flange_tcp
        dp = T1[:3, 3] - T0[:3, 3]
        r01 = matrix_to_rotvec(T0[:3, :3].T @ T1[:3, :3])
        length = float(np.linalg.norm(dp)) or float(np.linalg.norm(r01))
        prof = trapezoid(length, speed, accel)
        total, x = prof.duration, prof.s
        seed = [self._qt.copy()]

        def at(s: float) -> FloatArray | None:
            f = s / length if length else 1.0
            target = np.eye(4)
            target[:3, :3] = T0[:3, :3] @ rotvec_to_matrix(f * r01)
            target[:3, 3] = T0[:3, 3] + f * dp
            q = self.solve_ik(target, seed[0])
            if q is not None:
                seed[0] = q
            return q

        if self.solve_ik(T1, self._qt) is None:
            return MotionResult.failed(MotionFailure.UNREACHABLE, f"no IK solution for {pose}")
        return self._run(total, x, length, at)

    def move_until_contact(self, pose: FloatArray | list[float], speed: float = DEFAULT_TOOL_SPEED,
                           accel: float = DEFAULT_TOOL_ACCEL, force: float = DEFAULT_CONTACT_FORCE) -> MotionResult:
        """Nothing is ever touched by an arm without physics: a guarded move is a ``move_l`` that
        ``ARRIVED`` (or was ``HELD_UP`` when the IK lost the path on the way)."""
        check_contact_force(force)
        res = self.move_l(pose, speed, accel)
        if res.ok or (res.failure == MotionFailure.UNREACHABLE and res.duration_s > 0):
            end = Guarded.ARRIVED if res.ok else Guarded.HELD_UP
            return MotionResult.guarded_end(end, res.duration_s, res.message, res.failure)
        return res

    def actual_tcp_force(self) -> FloatArray:
        return np.zeros(6)

    def solve_ik(self, T_target: FloatArray, q_seed: FloatArray) -> FloatArray | None:
        """Joint angles reaching ``T_base_tcp = T_target`` near ``q_seed`` (see `ik_dls`)."""
        return ik_dls(T_target, q_seed, self.T_flange_tcp)

    def _run(self, total: float, x: Callable[[float], float], length: float,
             q_of_s: Callable[[float], FloatArray | None]) -> MotionResult:
        """Follow ``s = x(t)`` in real time; on stop, decelerate along the path."""
        self._stop.clear()
        t0 = time.perf_counter()
        t, s, sd = 0.0, 0.0, 0.0
        stopping = False
        while True:
            time.sleep(self.tick_s / self.time_scale)
            t_now = (time.perf_counter() - t0) * self.time_scale
            dt, t = t_now - t, t_now
            if self._stop.is_set() and not stopping:
                stopping = True
            if stopping:
                sd = max(sd - self.stop_decel * dt, 0.0)
                s_new = min(s + sd * dt, length)
            else:
                s_new = x(t)
                sd = (s_new - s) / dt if dt > 0 else 0.0
            q = q_of_s(s_new)
            if q is None:
                self._servo(self._qt, dt, rest=True)
                return MotionResult.failed(MotionFailure.UNREACHABLE, "IK lost the path", t)
            self._servo(q, dt)
            s = s_new
            if stopping and sd <= 0.0:
                self._settle(t)
                return MotionResult.failed(MotionFailure.STOPPED, "stopped", t)
            if not stopping and t >= total:
                return MotionResult.success(self._settle(t))

    def _settle(self, t: float) -> float:
        """Hold the target until the servo has converged on it; returns the motion time (s)."""
        t_end, t0 = t + SETTLE_MAX_S, time.perf_counter() - t / self.time_scale
        while self.servo.bandwidth_hz is not None and t < t_end:
            if float(np.max(np.abs(self._q - self._qt))) < SETTLE_TOL and not self._latency_pending():
                break
            time.sleep(self.tick_s / self.time_scale)
            t_now = (time.perf_counter() - t0) * self.time_scale
            self._servo(self._qt, t_now - t)
            t = t_now
        self._servo(self._qt, 0.0, rest=True)
        return t

    def _latency_pending(self) -> bool:
        return self._clock - self._t_change < self.servo.latency_s + self.tick_s

    def _servo(self, q_target: FloatArray, dt: float, rest: bool = False) -> None:
        """Advance the target to ``q_target`` and the joints by ``dt`` s of the servo model."""
        sp = self.servo
        qt = np.array(q_target, dtype=np.float64)
        if sp.bandwidth_hz is None:  # ideal: the joints are the target
            self._set(qt, np.zeros(6) if rest or dt <= 0 else (qt - self._q) / dt, qt)
            return
        self._clock += max(dt, 0.0)
        if not np.array_equal(qt, self._qt):
            self._t_change = self._clock
        self._history.append((self._clock, qt))
        t_cmd = self._clock - sp.latency_s
        while len(self._history) > 2 and self._history[1][0] <= t_cmd:
            self._history.pop(0)
        (ta, qa), (tb, qb) = self._history[0], self._history[min(1, len(self._history) - 1)]
        w = 0.0 if tb <= ta else min(max((t_cmd - ta) / (tb - ta), 0.0), 1.0)
        q_cmd = qa if t_cmd <= ta else (1 - w) * qa + w * qb
        alpha = 1.0 - np.exp(-2.0 * np.pi * np.asarray(sp.bandwidth_hz) * max(dt, 0.0))
        q = self._q + alpha * (q_cmd - self._q)
        self._set(q, np.zeros(6) if rest or dt <= 0 else (q - self._q) / dt, qt)

    def _set(self, q: FloatArray, qd: FloatArray, qt: FloatArray | None = None) -> None:
        with self._lock:
            self._q, self._qd = np.array(q), np.array(qd)
            if qt is not None:
                self._qt = np.array(qt)

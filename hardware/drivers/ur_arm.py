"""`URArm`: the UR5e behind `twin.robot.interface.Arm`, over ur_rtde's control and receive clients.

Every command is checked against a `hardware.drivers.envelope.SafetyEnvelope` first; a refused command
raises `EnvelopeViolation` and nothing is sent. Motions are sent *asynchronously*
(``moveJ/moveL(..., asynchronous=True)``) and then watched from Python, so that every wait
has a deadline of our own and ``stop()`` from another thread can interrupt them:

* done when the control script's async operation has finished and the arm is at the target
  (joints within ``joint_tol`` rad, TCP within ``position_tol`` m);
* `MotionFailure.PROTECTIVE_STOP` when the safety status bits say so;
* `MotionFailure.CONNECTION` when the clients lose the link, the state stream stops
  advancing for ``stale_s``, or the motion outlives ``2 T + motion_margin_s`` (``T`` the
  trapezoid duration of the move); the arm is then sent ``stopL``/``stopJ`` if still reachable;
* `MotionFailure.STOPPED` after ``stop()``; `MotionFailure.UNREACHABLE` when the controller's
  program ended (runtime error, e.g. no IK solution) or the arm halted short of the target;
* ``move_until_contact``: the same watch plus the TCP force (`Guard`); at the threshold
  ``stopL``, then back to where the contact began; how it ended is a `Guarded` outcome.

Planning (one IK, `hardware.drivers.planner.TwinPlanner`): every line (``move_l``, guarded line) is
planned before anything is sent by the twin's own planner, the mink IK `SimArm` uses, on the
twin's model of the cell, around ``obstacle_boxes`` — the boxes the policy saw, set by the
episode for each removal, less ``ignore`` (the object being picked); an empty cell (the fixed
geometry only) when none are set. A line it refuses is returned as that failure and never sent;
an obstacle set it cannot take raises `MotionRejected` when it is set. Each motion is appended to ``planned``
(duration from the UR trapezoid, planned end joints). In a real run the controller's
``getInverseKinematics`` (seeded with the planned joints) is a cross-check only: the largest
joint difference is kept in ``PlannedMotion.controller_ik_diff`` (rad).

``dry_run=True`` opens no connection: each motion is checked, planned and logged the same way;
the virtual state then moves to the planned end joints.

Note: ur_rtde's bindings hold the Python GIL while they block, so a `URArm` must not run in
the same process as a Python emulator of the controller (see
`hardware.emulate.ur_controller.EmulatorProcess`).
"""

from __future__ import annotations

import logging
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hardware.drivers.envelope import SafetyEnvelope, tcp_transform
from hardware.drivers.planner import TwinPlanner
from twin.errors import LinkError
from twin.geometry.box import Box
from twin.geometry.transforms import T_to_pose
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
from twin.robot.ur_kinematics import HOME_Q, fk_dh, joint_limit_failure

log = logging.getLogger(__name__)

RTDE_PORT, DASHBOARD_PORT, SCRIPT_PORT = 30004, 29999, 30003  # fixed in ur_rtde 1.6
POLL_S = 0.004


@dataclass(frozen=True)
class URArmConfig:
    host: str = "127.0.0.1"
    frequency: float = 500.0  # Hz, RTDE state rate asked of the controller
    tcp_offset: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # flange frame, UR pose
    payload_kg: float = 0.0
    connect_timeout_s: float = 3.0
    stale_s: float = 0.5  # state stream silent this long = connection lost
    motion_margin_s: float = 5.0
    stop_decel: float = 4.0  # m/s^2 (stopL) and rad/s^2 (stopJ)
    joint_tol: float = 1e-3  # rad
    position_tol: float = 1e-3  # m


@dataclass
class Guard:
    """The contact watch of a guarded move: the resisting force −F·d̂ along the unit motion
    direction ``d``; a contact episode starts above ``floor_share`` of the threshold (its TCP pose
    is kept) and ends below it; ``update`` is True once the threshold is reached."""

    direction: FloatArray
    force: float
    floor_share: float = 0.15
    contact_pose: FloatArray | None = None
    peak_n: float = 0.0
    _first: FloatArray | None = None

    def update(self, wrench: FloatArray, tcp_pose: list[float]) -> bool:
        f = float(-np.asarray(wrench)[:3] @ self.direction)
        self.peak_n = max(self.peak_n, f)
        if f > max(self.floor_share * self.force, 0.5):
            if self._first is None:
                self._first = np.array(tcp_pose, dtype=np.float64)
        else:
            self._first = None
        if f >= self.force:
            self.contact_pose = self._first if self._first is not None else np.array(tcp_pose, dtype=np.float64)
            return True
        return False


@dataclass
class PlannedMotion:
    kind: str  # "move_j" | "move_l"
    target: list[float]
    speed: float
    accel: float
    duration_s: float
    q_end: list[float] = field(default_factory=list)
    controller_ik_diff: float | None = None  # rad, max |q_controller_ik - q_end| (real runs)


class URArm:
    """A UR arm over RTDE; implements `twin.robot.interface.Arm`. Use as a context manager."""

    def __init__(self, config: URArmConfig | None = None, envelope: SafetyEnvelope | None = None,
                 dry_run: bool = False, dry_run_q0: FloatArray | list[float] | None = None,
                 planner: TwinPlanner | None = None):
        self.config = config or URArmConfig()
        self.envelope = envelope or SafetyEnvelope()
        self.dry_run = dry_run
        self.T_flange_tcp = tcp_transform(self.config.tcp_offset)
        self.planned: list[PlannedMotion] = []
        self._q = np.array(HOME_Q if dry_run_q0 is None else dry_run_q0, dtype=np.float64)
        self.planner = planner  # None: the cell's planner (`TwinPlanner.for_cell`), homed where it is first needed
        self._stop = threading.Event()
        self.link_lost = False  # set by a CONNECTION failure; the clients are not used again
        self._c: Any = None
        self._r: Any = None

    # connection -------------------------------------------------------------------------
    def connect(self) -> URArm:
        if self.dry_run:
            log.info("URArm dry run: no connection to %s", self.config.host)
            return self
        from hardware.drivers.probe import bounded, probe_dashboard, probe_rtde

        host, timeout = self.config.host, self.config.connect_timeout_s
        # Every step bounded by the timeout, before ur_rtde (which bounds only the TCP connect):
        # the dashboard's greeting, the RTDE version handshake, the script port's connect.
        probe_dashboard(host, DASHBOARD_PORT, timeout)
        probe_rtde(host, RTDE_PORT, timeout)
        try:
            socket.create_connection((host, SCRIPT_PORT), timeout=timeout).close()
        except OSError as exc:
            raise LinkError(f"UR controller {host}:{SCRIPT_PORT} unreachable: {exc}") from exc
        import rtde_control
        import rtde_receive

        setup_s = 10.0 + 4 * timeout  # the interfaces' own set-up (recipes, script upload)
        self._r = bounded(lambda: rtde_receive.RTDEReceiveInterface(host, self.config.frequency), setup_s,
                          f"UR controller {host}: RTDE receive set-up")
        self._c = bounded(lambda: rtde_control.RTDEControlInterface(host, self.config.frequency), setup_s,
                          f"UR controller {host}: RTDE control set-up")
        self._c.setTcp(list(self.config.tcp_offset))
        self._c.setPayload(self.config.payload_kg, [0.0, 0.0, 0.0])
        return self

    def recover(self, timeout_s: float = 5.0) -> bool:
        """After a protective stop: unlock it on the dashboard, re-upload the control script
        and wait (bounded) for it to run. True when the arm accepts motions again."""
        if self.dry_run:
            return True
        import dashboard_client

        dash = dashboard_client.DashboardClient(self.config.host)
        dash.connect()
        try:
            dash.unlockProtectiveStop()
            dash.closeSafetyPopup()
        finally:
            dash.disconnect()
        c, r = self._control(), self._receive()
        deadline = time.perf_counter() + timeout_s
        while r.isProtectiveStopped() and time.perf_counter() < deadline:
            time.sleep(0.01)
        c.reuploadScript()
        while not c.isProgramRunning() and time.perf_counter() < deadline:
            time.sleep(0.01)
        return bool(c.isProgramRunning() and not r.isProtectiveStopped())

    def start_recording(self, path: str) -> None:
        """ur_rtde's own file recording of ``timestamp, target_q, actual_q`` (CSV) until `close`
        — the log `clutternav replay` identifies the servo from."""
        if not self._receive().startFileRecording(str(path), ["timestamp", "target_q", "actual_q"]):
            raise LinkError(f"RTDE file recording to {path} could not start")
        self._recording = True

    _recording = False

    def stop_recording(self) -> None:
        """End the file recording (the CSV is complete afterwards); a no-op when none runs."""
        if self._recording and self._r is not None:
            self._r.stopFileRecording()
        self._recording = False

    def close(self) -> None:
        """Stop the control script and disconnect; after a lost link, only disconnect
        (ur_rtde's own reconnect logic would block on a dead controller)."""
        self.stop_recording()
        for client in (self._c, self._r):
            if client is None:
                continue
            try:
                if client is self._c and not self.link_lost and client.isConnected():
                    client.stopScript()
                client.disconnect()
            except RuntimeError as exc:
                log.warning("URArm: disconnect failed: %s", exc)
        self._c = self._r = None

    def __enter__(self) -> URArm:
        return self.connect()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # state ------------------------------------------------------------------------------
    def actual_q(self) -> FloatArray:
        return self._q.copy() if self.dry_run else np.array(self._receive().getActualQ())

    def target_q(self) -> FloatArray:
        """The controller's commanded joints now (RTDE ``target_q``, rad; the dry run's: where it is)."""
        return self._q.copy() if self.dry_run else np.array(self._receive().getTargetQ())

    def actual_tcp_pose(self) -> FloatArray:
        if self.dry_run:
            return T_to_pose(fk_dh(self._q) @ self.T_flange_tcp)
        return np.array(self._receive().getActualTCPPose())

    def robot_mode(self) -> int:
        return 7 if self.dry_run else int(self._receive().getRobotMode())

    def safety_mode(self) -> int:
        return 1 if self.dry_run else int(self._receive().getSafetyMode())

    def is_protective_stopped(self) -> bool:
        return False if self.dry_run else bool(self._receive().isProtectiveStopped())

    def program_running(self) -> bool:
        return True if self.dry_run else bool(self._control().isProgramRunning())

    def _receive(self) -> Any:
        if self._r is None:
            raise LinkError("URArm is not connected; call connect() first")
        return self._r

    def _control(self) -> Any:
        if self._c is None:
            raise LinkError("URArm is not connected; call connect() first")
        return self._c

    # motions ----------------------------------------------------------------------------
    def move_j(self, q: FloatArray | list[float], speed: float = DEFAULT_JOINT_SPEED,
               accel: float = DEFAULT_JOINT_ACCEL) -> MotionResult:
        q1 = check_joints(q, "move_j")
        check_speed(speed, accel, joint_space=True)
        if (beyond := joint_limit_failure(q1)) is not None:  # the arm's own limits, as the twin's
            return beyond
        q0 = self._q if self.dry_run else self.actual_q()
        self.envelope.check_move_j(q1, speed, accel, start_q=q0, T_flange_tcp=self.T_flange_tcp)
        duration = trapezoid(float(np.max(np.abs(q1 - q0))), speed, accel).duration
        self._plan("move_j", q1, speed, accel, duration, q1)
        if self.dry_run:
            return MotionResult.success(duration)
        return self._execute("move_j", q1, speed, accel, duration)

    def move_l(self, pose: FloatArray | list[float], speed: float = DEFAULT_TOOL_SPEED,
               accel: float = DEFAULT_TOOL_ACCEL) -> MotionResult:
        p1, _, duration, refused = self._line("move_l", pose, speed, accel)
        if refused is not None:
            return refused
        return self._execute("move_l", p1, speed, accel, duration)

    def _line(self, kind: str, pose: FloatArray | list[float], speed: float, accel: float
              ) -> tuple[FloatArray, FloatArray, float, MotionResult | None]:
        """Check and plan a TCP line (arguments, envelope, the twin's planner): the target pose,
        the start pose, the trapezoid's duration and — when the line ends here (refused by the
        planner, or a dry run) — the result to return."""
        p1 = check_pose(pose, kind)
        check_speed(speed, accel, joint_space=False)
        start = self.actual_tcp_pose()
        self.envelope.check_move_l(p1, speed, accel, start_pose=start)
        duration = trapezoid(float(np.linalg.norm(p1[:3] - start[:3])), speed, accel).duration
        planned = self._plan_line(kind, p1, speed, accel, duration)
        if isinstance(planned, MotionResult):
            return p1, start, duration, planned
        return p1, start, duration, MotionResult.success(duration) if self.dry_run else None

    def move_until_contact(self, pose: FloatArray | list[float], speed: float = DEFAULT_TOOL_SPEED,
                           accel: float = DEFAULT_TOOL_ACCEL, force: float = DEFAULT_CONTACT_FORCE) -> MotionResult:
        """A guarded ``moveL`` (the same contract as `twin.robot.guarded`): the TCP force sensor is
        zeroed (``zeroFtSensor``), the line is sent asynchronously, and while it runs the part of
        ``getActualTCPForce()`` opposing the motion is watched; at ``force`` N the arm is halted
        (``stopL``) and moved back to where that contact began. How it ended (`Guarded`):
        ``CONTACT``; ``ARRIVED``; ``HELD_UP`` when the arm stopped short without that force (a
        protective stop — what a collision is on a real controller — or the arm halted short of
        the target), the failure kept; ``BACKOFF_FAILED`` when the move back failed. A lost link or
        ``stop()`` is returned as that failure. A dry run plans it as a ``move_l`` (``ARRIVED``)."""
        check_contact_force(force)
        p1, start, duration, refused = self._line("move_until_contact", pose, speed, accel)
        if refused is not None:
            return refused if not refused.ok else MotionResult.guarded_end(Guarded.ARRIVED, refused.duration_s)
        d = p1[:3] - start[:3]
        if np.linalg.norm(d) < 1e-9:
            return MotionResult.guarded_end(Guarded.ARRIVED, 0.0)
        self._control().zeroFtSensor()
        guard = Guard(d / np.linalg.norm(d), float(force))
        res = self._execute("move_l", p1, speed, accel, duration, guard)
        if guard.contact_pose is None:
            if res.ok:
                return MotionResult.guarded_end(Guarded.ARRIVED, res.duration_s)
            held = res.failure in (MotionFailure.PROTECTIVE_STOP, MotionFailure.COLLISION) or (
                res.failure == MotionFailure.UNREACHABLE and res.duration_s > 0)
            if held:  # stopped short of the goal without the force on the tool
                return MotionResult.guarded_end(Guarded.HELD_UP, res.duration_s, f"held up: {res.message}",
                                                res.failure)
            return res  # a lost link, stop(): not an outcome of the guarded move
        msg = f"contact at {guard.peak_n:.1f} N"
        if self._planner().inside(self._q if self.dry_run else self.actual_q()):  # as the twin's guarded move
            return MotionResult.guarded_end(Guarded.BACKOFF_FAILED, res.duration_s,
                                            f"{msg}; back-off refused: the arm is inside an obstacle",
                                            MotionFailure.COLLISION)
        back_speed = min(speed, 0.05)
        self.envelope.check_move_l(guard.contact_pose, back_speed, accel, start_pose=self.actual_tcp_pose())
        back = self._execute("move_l", guard.contact_pose, back_speed, accel,
                             trapezoid(float(np.linalg.norm(guard.contact_pose[:3] - self.actual_tcp_pose()[:3])),
                                       back_speed, accel).duration)
        if back.ok:
            return MotionResult.guarded_end(Guarded.CONTACT, res.duration_s + back.duration_s, msg)
        return MotionResult.guarded_end(Guarded.BACKOFF_FAILED, res.duration_s + back.duration_s,
                                        f"{msg}; back-off: {back.message}", back.failure)

    def stop(self) -> None:
        """Interrupt the running motion (it returns STOPPED); outside a motion, stopL now."""
        self._stop.set()
        if not self.dry_run and self._c is not None and not self._moving:
            self._c.stopL(self.config.stop_decel)

    _moving = False

    def _planner(self) -> TwinPlanner:
        if self.planner is None:
            self.planner = TwinPlanner.for_cell(self._q if self.dry_run else self.actual_q())
        return self.planner

    @property
    def obstacle_boxes(self) -> list[Box] | None:
        """The boxes the planner plans around (the policy's view of the pile); None: none."""
        return self._planner().obstacle_boxes

    @obstacle_boxes.setter
    def obstacle_boxes(self, boxes: list[Box] | None) -> None:
        self._planner().set_boxes(boxes, self._q if self.dry_run else self.actual_q())

    @property
    def ignore(self) -> set[str]:
        """Names among the obstacle boxes that are not obstacles (the object being picked)."""
        return self._planner().ignored

    @ignore.setter
    def ignore(self, names: set[str]) -> None:
        self._planner().ignored = set(names)

    def _plan_line(self, kind: str, p1: FloatArray, speed: float, accel: float,
                   duration: float) -> PlannedMotion | MotionResult:
        """Plan a line with the twin's planner from the present joints; a refusal is returned
        (nothing is sent). In a real run the controller's IK cross-checks the end joints."""
        q0 = self._q if self.dry_run else self.actual_q()
        plan = self._planner().plan_l(q0, p1, speed, accel, self.T_flange_tcp)
        if isinstance(plan, MotionResult):
            log.warning("URArm: %s to %s refused by the planner: %s", kind, np.round(p1, 4).tolist(), plan.message)
            return plan
        motion = self._plan(kind, p1, speed, accel, duration, plan.q[-1])
        if not self.dry_run and not self.link_lost and self._link_alive():  # never block on a dead link
            try:
                q_ctrl = np.asarray(self._control().getInverseKinematics(list(p1), list(plan.q[-1])), float)
                if q_ctrl.shape == (6,):  # an empty answer (controller stopped, script not running): no check
                    motion.controller_ik_diff = float(np.max(np.abs(q_ctrl - plan.q[-1])))
            except RuntimeError as exc:  # the controller found no solution: reported, not fatal
                log.warning("URArm: controller IK cross-check failed for %s: %s", kind, exc)
        return motion

    def _plan(self, kind: str, target: FloatArray, speed: float, accel: float,
              duration: float, q_end: FloatArray) -> PlannedMotion:
        motion = PlannedMotion(kind, target.tolist(), speed, accel, duration, np.asarray(q_end).tolist())
        self.planned.append(motion)
        log.info("%s %s -> %s (v=%s, a=%s, %.2f s)", "dry run" if self.dry_run else "plan", kind, motion.target,
                 speed, accel, duration)
        if self.dry_run:
            self._q = np.array(q_end)
        return motion

    def _execute(self, kind: str, target: FloatArray, speed: float, accel: float,
                 duration: float, guard: Guard | None = None) -> MotionResult:
        c, r, cfg = self._control(), self._receive(), self.config
        if self.link_lost:
            return MotionResult.failed(MotionFailure.CONNECTION, "link to the controller lost")
        if not self._link_alive():
            self.link_lost = True
            return MotionResult.failed(MotionFailure.CONNECTION,
                                       f"link to the controller lost (no robot state for {cfg.stale_s} s)")
        if r.isProtectiveStopped():
            return MotionResult.failed(MotionFailure.PROTECTIVE_STOP, "arm is protective-stopped")
        self._stop.clear()
        self._moving = True
        t0 = time.perf_counter()
        try:
            op_before = c.getAsyncOperationProgressEx().operationId()
            send = c.moveJ if kind == "move_j" else c.moveL
            if not send(target.tolist(), speed, accel, True):
                return self._diagnose(kind, 0.0, "controller refused the command")
            deadline = t0 + 2.0 * duration + cfg.motion_margin_s
            last_stamp, last_change = r.getTimestamp(), time.perf_counter()
            while True:
                time.sleep(POLL_S)
                now = time.perf_counter()
                if r.isProtectiveStopped():
                    return self._fail(MotionFailure.PROTECTIVE_STOP, "protective stop", now - t0)
                if not (c.isConnected() and r.isConnected()):
                    return self._fail(MotionFailure.CONNECTION, "connection lost", now - t0)
                stamp = r.getTimestamp()
                if stamp != last_stamp:
                    last_stamp, last_change = stamp, now
                elif now - last_change > cfg.stale_s:
                    return self._fail(MotionFailure.CONNECTION,
                                      f"no robot state for {cfg.stale_s} s", now - t0)
                if now > deadline:
                    return self._fail(MotionFailure.CONNECTION,
                                      f"motion not finished after {now - t0:.1f} s", now - t0)
                if self._stop.is_set():
                    self._halt(kind)
                    return MotionResult.failed(MotionFailure.STOPPED, "stop() called", now - t0)
                if guard is not None and guard.update(np.array(r.getActualTCPForce()), r.getActualTCPPose()):
                    self._halt(kind)
                    self._wait_halted(c)
                    return MotionResult(True, None, time.perf_counter() - t0, "contact")
                status = c.getAsyncOperationProgressEx()
                if not status.isAsyncOperationRunning() and status.operationId() != op_before:
                    break  # our operation (a new id) has finished
            return self._check_arrival(kind, target, time.perf_counter() - t0)
        finally:
            self._moving = False

    def _wait_halted(self, c: Any) -> None:
        """After stopL: until the async operation has ended (bounded by ``stale_s``)."""
        t_end = time.perf_counter() + self.config.stale_s
        while c.getAsyncOperationProgressEx().isAsyncOperationRunning() and time.perf_counter() < t_end:
            time.sleep(POLL_S)

    def _link_alive(self) -> bool:
        """Before sending anything: both clients connected and the state stream still advancing
        (a link dropped between motions would otherwise be found by ur_rtde's own reconnect,
        which blocks for minutes)."""
        c, r, cfg = self._control(), self._receive(), self.config
        if not (c.isConnected() and r.isConnected()):
            return False
        stamp, t_end = r.getTimestamp(), time.perf_counter() + cfg.stale_s
        while time.perf_counter() < t_end:
            time.sleep(POLL_S)
            if r.getTimestamp() != stamp:
                return True
        return False

    def _check_arrival(self, kind: str, target: FloatArray, elapsed: float) -> MotionResult:
        cfg, r = self.config, self._receive()
        for _ in range(5):  # the receive stream may lag the control stream by a cycle
            if kind == "move_j":
                err = float(np.max(np.abs(np.array(r.getActualQ()) - target)))
                ok = err <= cfg.joint_tol
            else:
                err = float(np.linalg.norm(np.array(r.getActualTCPPose())[:3] - target[:3]))
                ok = err <= cfg.position_tol
            if ok:
                return MotionResult.success(elapsed)
            time.sleep(POLL_S)
        return self._diagnose(kind, elapsed, f"halted {err:.4g} short of the target")

    def _diagnose(self, kind: str, elapsed: float, what: str) -> MotionResult:
        """Why a motion ended short. The control and receive clients are two RTDE sessions: the
        end of the operation can arrive on one before the safety bits on the other, so the
        protective stop is looked for over a few cycles (at most ``stale_s / 2``) first."""
        t_end = time.perf_counter() + 0.5 * self.config.stale_s
        while self._r is not None:
            if self._r.isProtectiveStopped():
                return MotionResult.failed(MotionFailure.PROTECTIVE_STOP, "protective stop", elapsed)
            if time.perf_counter() >= t_end:
                break
            time.sleep(POLL_S)
        if self._c is not None and not self._c.isProgramRunning():
            return MotionResult.failed(MotionFailure.UNREACHABLE,
                                       f"{kind}: controller program ended ({what})", elapsed)
        return MotionResult.failed(MotionFailure.UNREACHABLE, f"{kind}: {what}", elapsed)

    def _fail(self, failure: MotionFailure, message: str, elapsed: float) -> MotionResult:
        log.warning("URArm: %s", message)
        if failure == MotionFailure.CONNECTION:
            self.link_lost = True
        elif failure != MotionFailure.PROTECTIVE_STOP:
            self._halt("move_l")
        return MotionResult.failed(failure, message, elapsed)

    def _halt(self, kind: str) -> None:
        c = self._c
        if c is None or not c.isConnected():
            return
        try:
            (c.stopJ if kind == "move_j" else c.stopL)(self.config.stop_decel)
        except RuntimeError as exc:
            log.warning("URArm: stop after fault failed: %s", exc)

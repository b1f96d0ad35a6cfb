"""A UR e-Series controller emulator: robot state, registers, and the three network servers.

`URControllerEmulator` owns what the real controller owns — robot mode, safety mode, the
program's runtime state, the RTDE input/output registers, the TCP offset — and executes
motions through a `twin.robot.interface.Arm` backend (`SimArm`, or `KinematicArmEmulator` in tests).
It serves

* RTDE on ``rtde_port`` (30004): `hardware.emulate.rtde_server.RTDEServer`,
* the dashboard server on ``dashboard_port`` (29999): `hardware.emulate.dashboard`,
* the script port ``script_port`` (30003): `hardware.emulate.script_server`, which runs
  ur_rtde's uploaded control script as `ControlScript`.

A sampler thread reads the backend at ``state_rate_hz`` (the controller's 500 Hz cycle) and
publishes one consistent snapshot; RTDE streams read that snapshot, so they never wait for the
backend. A backend that publishes its own state (``state_sample()``: the twin's arm, whose
physics lock a motion holds) is read without ``lock`` — the sampler never waits on the physics,
as a real controller streams at 500 Hz whatever it is doing; others are read under ``lock``.
``actual_TCP_force`` is the backend's ``actual_tcp_force()`` (the
twin's contact wrench on the tool; zero for an arm without physics) less the offset taken by
``zero_ftsensor()``. Velocities: the backend's ``actual_qd()`` when it has one, else
the finite difference of ``q`` over the sampler period; the TCP speed is the backend's (the
twin's site velocity) when it publishes one, else the finite difference of the TCP pose (linear
m/s, angular rad/s as a rotation-vector rate in base).

Fault injection: `protective_stop`, `drop_connection`. `EmulatorProcess` runs the emulator in
a child process, which is required when the ur_rtde client runs in the same Python program.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hardware.emulate.child_process import ChildServer, serve_in_child
from hardware.emulate.dashboard import DashboardServer
from hardware.emulate.modes import RobotMode, RuntimeState, SafetyMode
from hardware.emulate.rtde_server import RTDEServer, output_type
from hardware.emulate.script_server import ControlScript, ScriptServer
from twin.geometry.transforms import T_to_pose, pose_to_T
from twin.robot.interface import Arm, FloatArray, MotionFailure, MotionResult

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ControllerConfig:
    host: str = "127.0.0.1"
    rtde_port: int = 30004
    dashboard_port: int = 29999
    script_port: int = 30003
    version: tuple[int, int, int, int] = (5, 11, 1, 108318)  # PolyScope 5.11.1
    serial_number: str = "20205500000"
    model: str = "UR5"
    state_rate_hz: float = 500.0
    powered: bool = True  # start in RUNNING (powered, brakes released) rather than POWER_OFF
    unlock_delay_s: float = 0.0  # the real controller refuses unlocking for 5 s
    # fault injection: after answering this RTDE package type ("V", "v", "O", "S") every session
    # goes silent (a controller that hangs mid-handshake); "" never
    rtde_stall_after: str = ""


class URControllerEmulator:
    """The emulated controller; use as a context manager or call `start` / `close`."""

    def __init__(self, arm: Arm, lock: threading.RLock | None = None,
                 config: ControllerConfig | None = None) -> None:
        self.arm, self.lock = arm, lock or threading.RLock()
        self.config = cfg = config or ControllerConfig()
        self.controller_version = cfg.version
        self.robot_mode = RobotMode.RUNNING if cfg.powered else RobotMode.POWER_OFF
        self.safety_mode = SafetyMode.NORMAL
        self.runtime_state = RuntimeState.STOPPED
        self.protective_stop_time = 0.0
        self.payload = 0.0
        self.ft_offset = np.zeros(6)  # zero_ftsensor(): the wrench subtracted from actual_TCP_force
        self.T_flange_tcp = np.eye(4)
        self.messages: list[str] = []  # textmsg() and runtime errors, in order
        self._regs: dict[str, Any] = {}  # input registers, written by RTDE clients
        self._outputs: dict[str, Any] = {}  # output registers, written by the program
        self._snapshot: dict[str, Any] = {}
        self._t0 = time.perf_counter()
        self._stop = threading.Event()
        self.program: ControlScript | None = None
        self.rtde = RTDEServer(self, cfg.host, cfg.rtde_port)
        self.rtde.stall_after = cfg.rtde_stall_after
        self.dashboard = DashboardServer(self, cfg.host, cfg.dashboard_port)
        self.script = ScriptServer(self, cfg.host, cfg.script_port)
        self._sampler = threading.Thread(target=self._sample_loop, name="ur-state", daemon=True)

    def start(self) -> URControllerEmulator:
        self._sample()
        self._sampler.start()
        for server in (self.rtde, self.dashboard, self.script):
            server.start()
        return self

    def close(self) -> None:
        self.stop_program()
        self._stop.set()
        for server in (self.script, self.dashboard, self.rtde):
            server.close()
        self._sampler.join(timeout=2.0)

    def __enter__(self) -> URControllerEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # RegisterBus (RTDE) -----------------------------------------------------------------
    def read(self, names: Sequence[str]) -> list[Any]:
        snap, regs = self._snapshot, self._regs
        return [snap[n] if n in snap else regs.get(n, _zero(n)) for n in names]

    def write(self, values: dict[str, Any]) -> None:
        """Input registers from an RTDE client."""
        self._regs.update(values)

    def register(self, name: str) -> Any:
        """An input register as the program reads it."""
        return self._regs.get(name, _zero(name))

    def write_outputs(self, values: dict[str, Any]) -> None:
        """Output registers written by the program; published with the next state sample,
        so a client never sees "done" together with a pre-motion pose."""
        self._outputs.update(values)

    # state ------------------------------------------------------------------------------
    @property
    def program_running(self) -> bool:
        return self.runtime_state == RuntimeState.PLAYING

    @property
    def protective_stopped(self) -> bool:
        return self.safety_mode == SafetyMode.PROTECTIVE_STOP

    @property
    def can_move(self) -> bool:
        return self.robot_mode == RobotMode.RUNNING and self.safety_mode == SafetyMode.NORMAL

    def state(self, name: str) -> Any:
        return self._snapshot[name]

    def _sample_loop(self) -> None:
        period = 1.0 / self.config.state_rate_hz
        deadline = time.perf_counter()
        while not self._stop.is_set():
            deadline += period
            time.sleep(max(deadline - time.perf_counter(), 0.0))
            try:
                self._sample()
            except Exception:  # a backend glitch must not kill the controller
                log.exception("state sampling failed")

    def _sample(self) -> None:
        outputs = dict(self._outputs)  # copied before the arm is read: see `write_outputs`
        now = time.perf_counter() - self._t0
        published = getattr(self.arm, "state_sample", None)
        qd: np.ndarray | None
        speed: np.ndarray | None = None
        if published is not None:  # published by the physics thread: never wait on its lock
            q, qd, qt, pose, wrench, speed = (np.asarray(v, dtype=np.float64) for v in published())
        else:
            with self.lock:
                q = np.asarray(self.arm.actual_q(), dtype=np.float64)
                pose = np.asarray(self.arm.actual_tcp_pose(), dtype=np.float64)
                qd_fn = getattr(self.arm, "actual_qd", None)
                qd = np.asarray(qd_fn(), dtype=np.float64) if qd_fn else None
                tq_fn = getattr(self.arm, "target_q", None)  # the trajectory target, when the arm has a servo
                qt = np.asarray(tq_fn(), dtype=np.float64) if tq_fn else q
                f_fn = getattr(self.arm, "actual_tcp_force", None)
                wrench = np.asarray(f_fn(), dtype=np.float64) if f_fn else np.zeros(6)
        prev = self._snapshot
        dt = now - prev["timestamp"] if prev else 0.0
        if qd is None:
            qd = (q - np.asarray(prev["actual_q"])) / dt if dt > 0 else np.zeros(6)
        tcp_speed = np.zeros(6) if speed is None else speed
        if dt > 0 and speed is None:
            T0, T1 = pose_to_T(prev["actual_TCP_pose"]), pose_to_T(pose)
            tcp_speed[:3] = (T1[:3, 3] - T0[:3, 3]) / dt
            tcp_speed[3:] = T_to_pose(np.linalg.inv(T0) @ T1)[3:] @ T0[:3, :3].T / dt
        robot_bits = int(self.robot_mode >= RobotMode.POWER_ON) | (int(self.program_running) << 1)
        safety_bits = 1 << (self.safety_mode - 1) if self.safety_mode <= 2 else 0
        if self.protective_stopped:
            safety_bits |= 1 << 2 | 1 << 10  # IS_PROTECTIVE_STOPPED, STOPPED_DUE_TO_SAFETY
        ql, pl, qdl, sl = q.tolist(), pose.tolist(), qd.tolist(), tcp_speed.tolist()
        self._snapshot = {
            "timestamp": now, "actual_q": ql, "target_q": qt.tolist(), "actual_qd": qdl, "target_qd": qdl,
            "actual_TCP_pose": pl, "target_TCP_pose": pl, "actual_TCP_speed": sl,
            "target_TCP_speed": sl, "robot_mode": int(self.robot_mode),
            "safety_mode": int(self.safety_mode), "safety_status": int(self.safety_mode),
            "runtime_state": int(self.runtime_state), "robot_status_bits": robot_bits,
            "safety_status_bits": safety_bits, "speed_scaling": 1.0,
            "target_speed_fraction": 1.0, "joint_mode": [253] * 6, "payload": self.payload,
            "actual_main_voltage": 48.0, "actual_robot_voltage": 48.0,
            "joint_temperatures": [30.0] * 6, "tool_output_voltage": 24,
            "actual_execution_time": 0.1,
            "actual_TCP_force": (wrench - self.ft_offset).tolist(),
            **outputs,
        }

    # motions (called by the running program) --------------------------------------------
    def execute_move(self, kind: str, target: FloatArray, speed: float,
                     accel: float) -> MotionResult:
        """Run one blocking motion on the backend; protective stops win over STOPPED."""
        if not self.can_move:
            return MotionResult.failed(MotionFailure.PROTECTIVE_STOP, "robot cannot move")
        move = self.arm.move_j if kind == "movej" else self.arm.move_l
        result = move(target, speed, accel)
        if not result.ok and self.protective_stopped:
            return MotionResult.failed(MotionFailure.PROTECTIVE_STOP, "protective stop",
                                       result.duration_s)
        return result

    def zero_ft_sensor(self) -> None:
        """URScript ``zero_ftsensor()``: the wrench now reads zero from here on."""
        snap = self._snapshot.get("actual_TCP_force")
        self.ft_offset = self.ft_offset + np.asarray(snap if snap is not None else np.zeros(6), dtype=np.float64)

    def set_tcp(self, pose: FloatArray) -> None:
        self.T_flange_tcp = pose_to_T(pose)
        setter = getattr(self.arm, "set_tcp", None)
        if setter is not None:
            with self.lock:
                setter(pose)

    # program lifecycle ------------------------------------------------------------------
    def run_program(self, program: ControlScript) -> None:
        """Start ``program`` (stopping any running one), as the secondary client's upload."""
        self.stop_program()
        if self.robot_mode != RobotMode.RUNNING or self.protective_stopped:
            self.messages.append("program not started: robot not running or stopped")
            return
        self.program = program
        self.runtime_state = RuntimeState.PLAYING
        program.start()

    def stop_program(self) -> None:
        program = self.program
        if program is not None:
            program.request_stop()
            self.arm.stop()
            program.join(timeout=2.0)
        self.program = None
        self.runtime_state = RuntimeState.STOPPED

    def program_ended(self, program: ControlScript, error: str = "") -> None:
        if error:
            self.messages.append(error)
        if self.program is program:
            self.runtime_state = RuntimeState.STOPPED

    def play(self) -> bool:
        if self.program is None or not self.can_move:
            return False
        self.runtime_state = RuntimeState.PLAYING
        return True

    def pause(self) -> bool:
        if self.program is None:
            return False
        self.runtime_state = RuntimeState.PAUSED
        self.arm.stop()
        return True

    # safety (dashboard and fault injection) ---------------------------------------------
    def protective_stop(self) -> None:
        """Fault injection: the arm stops, safety mode PROTECTIVE_STOP, the program pauses."""
        self.safety_mode = SafetyMode.PROTECTIVE_STOP
        self.protective_stop_time = time.perf_counter()
        if self.program is not None:
            self.runtime_state = RuntimeState.PAUSED
        self.arm.stop()

    def unlock_protective_stop(self) -> bool:
        if not self.protective_stopped:
            return True
        if time.perf_counter() - self.protective_stop_time < self.config.unlock_delay_s:
            return False
        self.safety_mode = SafetyMode.NORMAL
        return True

    def drop_connection(self, refuse_s: float = 0.0) -> None:
        """Fault injection: close every client socket; refuse new ones for ``refuse_s``."""
        for server in (self.rtde, self.dashboard, self.script):
            server.drop_clients()
        if refuse_s > 0.0:
            self.rtde.refuse_until = self.dashboard.refuse_until = self.script.refuse_until = (
                time.perf_counter() + refuse_s)

    def set_robot_mode(self, mode: RobotMode) -> None:
        if mode != RobotMode.RUNNING:
            self.stop_program()
        self.robot_mode = mode


def _zero(name: str) -> Any:
    t = output_type(name)
    if t.startswith("VECTOR6"):
        return [0] * 6 if "INT" in t else [0.0] * 6
    if t == "VECTOR3D":
        return [0.0] * 3
    if t == "DOUBLE":
        return 0.0
    return False if t == "BOOL" else 0


# Running the emulator in its own process ------------------------------------------------
# ur_rtde's Python bindings keep the GIL while they block on the network, so a ur_rtde client
# and this (pure Python) emulator cannot share a process: the client would wait for replies
# that the emulator's threads can never send. `EmulatorProcess` runs the emulator in a child
# process and forwards fault injection and state queries over a pipe.

_REMOTE_CALLS = frozenset({
    "protective_stop", "drop_connection", "unlock_protective_stop", "play", "pause",
    "stop_program", "set_robot_mode", "info",
})


def _info(emu: URControllerEmulator) -> dict[str, Any]:
    program = emu.program
    return {
        "robot_mode": int(emu.robot_mode), "safety_mode": int(emu.safety_mode),
        "runtime_state": int(emu.runtime_state), "messages": list(emu.messages),
        "commands": list(program.commands) if program else [],
        "dashboard_requests": list(emu.dashboard.requests),
        "programs_received": len(emu.script.programs),
        "actual_q": emu.state("actual_q"), "actual_TCP_pose": emu.state("actual_TCP_pose"),
        "stream_packages": [s.sent_packages for s in emu.rtde.sessions],
    }


def _build(config: ControllerConfig, arm_factory: Callable[[], Arm]) -> URControllerEmulator:
    emu = URControllerEmulator(arm_factory(), config=config)
    try:
        emu.start()
    except OSError as exc:
        raise OSError(f"cannot bind {config.host}: {exc}") from None
    return emu


def _child_main(conn: Any, config: ControllerConfig, arm_factory: Callable[[], Arm]) -> None:
    serve_in_child(conn, lambda: _build(config, arm_factory), _info)


class EmulatorProcess(ChildServer):
    """`URControllerEmulator` in a child process (spawned), controlled over a pipe.

    ``arm_factory`` must be picklable (a module-level callable); it builds the backend in the
    child. Every call has a timeout, so a wedged child raises instead of hanging a test.
    """

    def __init__(self, config: ControllerConfig | None = None,
                 arm_factory: Callable[[], Arm] | None = None, timeout_s: float = 20.0) -> None:
        from hardware.emulate.kinematic_arm import KinematicArmEmulator

        self.config = config or ControllerConfig()
        super().__init__(_child_main, (self.config, arm_factory or KinematicArmEmulator), _REMOTE_CALLS,
                         "UR emulator", timeout_s)

    def start(self) -> EmulatorProcess:
        super().start()
        return self

    def __enter__(self) -> EmulatorProcess:
        return self.start()

    def protective_stop(self, delay_s: float = 0.0) -> None:
        """Raise a protective stop now, or ``delay_s`` later (timed in the child, so it fires
        while this process is blocked inside a ur_rtde call)."""
        self.call("protective_stop", delay_s=delay_s)

    def drop_connection(self, refuse_s: float = 0.0, delay_s: float = 0.0) -> None:
        self.call("drop_connection", refuse_s, delay_s=delay_s)

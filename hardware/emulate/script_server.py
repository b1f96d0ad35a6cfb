"""The script port (TCP 30003) and the emulation of ur_rtde's uploaded control script.

`ScriptServer` accepts URScript text. A program is a top-level ``def name():`` … ``end`` block
(``end`` in column 0 closes it). When the program is ur_rtde's control script — recognised by
``def rtde_control():`` and its ``# NODE_CONTROL_LOOP_BEGINS`` marker — the controller runs a
`ControlScript`, which *behaves like that script* (ur_rtde 1.6.x), register by register:

* registers are offset by the script's ``reg_offset_int`` / ``reg_offset_float`` (0, or 24
  with ``FLAG_UPPER_RANGE_REGISTERS``): command id in ``input_int_register_{off}``, arguments
  in ``input_double_register_{off}…``, async flag in ``input_int_register_{off+1}``;
* main loop at 500 Hz (``sync()``): ``cmd == 0`` → not executing, ``output_int_register_{off}``
  := 1 (ready); a new ``cmd != 0`` while not executing → ``process_cmd``, which writes 2 (done)
  when it returns, except for 255 (stop script), which ends the program;
* async moves (flag 1) run in a move thread and report in ``output_int_register_{off+2}``:
  ``count·2^16 + op_id·2^24 (+ 2^15 + progress while running)``, count and id mod 128.

Motions go through ``controller.execute_move``. A protective stop or a dashboard ``pause``
pauses the program; after ``play`` the interrupted motion continues to its target, as URScript
does. A motion that cannot run (IK failure, joint limit) and commands this emulator does not
implement (servo/speed/force modes …) end the program with a runtime error in
``controller.messages``. Anything else sent to the port (not ur_rtde's script) is logged and
not run.
"""

from __future__ import annotations

import logging
import re
import socket
import threading
import time
from typing import Any, Protocol

import numpy as np

from hardware.emulate.modes import RuntimeState
from hardware.emulate.tcp_service import TcpService
from twin.geometry.transforms import T_to_pose, pose_to_T
from twin.robot.interface import MotionFailure
from twin.robot.ur_kinematics import fk_dh, ik_dls


class ScriptHost(Protocol):
    """What the script port and the emulated control script may ask of their controller
    (`URControllerEmulator` is one): registers, state, motions, and the program's life cycle."""

    arm: Any  # the backend arm (`twin.robot.interface.Arm`, optionally ``solve_ik``)
    T_flange_tcp: np.ndarray
    runtime_state: RuntimeState
    messages: list[str]

    def register(self, name: str) -> Any: ...
    def write_outputs(self, values: dict[str, Any]) -> None: ...
    def state(self, name: str) -> Any: ...
    def execute_move(self, kind: str, target: np.ndarray, speed: float, accel: float) -> Any: ...
    def zero_ft_sensor(self) -> None: ...
    def set_tcp(self, pose: np.ndarray) -> None: ...
    def protective_stop(self) -> None: ...
    def run_program(self, program: Any) -> None: ...
    def program_ended(self, program: Any, error: str = "") -> None: ...

log = logging.getLogger(__name__)

SYNC_S = 0.002  # one controller cycle
READY, DONE = 1, 2
MOVEJ, MOVEJ_IK, MOVEL, MOVEL_FK = 1, 2, 3, 4
STOPL, STOPJ, STOP_SCRIPT = 33, 34, 255
ZERO_FTSENSOR = 8
GET_IK_ARGS = 30
NO_OPS = {17, 20, 21, 35}  # set_payload, force damping/gain, set_watchdog
_OFFSET = re.compile(r"global reg_offset_(int|float)\s*=\s*(?:#[^\n]*\n)?\s*(\d+)")


class ProgramError(RuntimeError):
    """A URScript runtime error: the program stops."""


def parse_control_script(text: str) -> tuple[int, int] | None:
    """``(int_offset, float_offset)`` if ``text`` is ur_rtde's control script, else None."""
    if "def rtde_control():" not in text or "# NODE_CONTROL_LOOP_BEGINS" not in text:
        return None
    found = dict((kind, int(value)) for kind, value in _OFFSET.findall(text))
    return found.get("int", 0), found.get("float", 0)


class ControlScript:
    """ur_rtde's control script, running on the emulated controller in its own thread."""

    def __init__(self, controller: ScriptHost, int_offset: int = 0,
                 float_offset: int = 0) -> None:
        self.c, self.io, self.fo = controller, int_offset, float_offset
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._main, name="rtde_control", daemon=True)
        self._move_thread: threading.Thread | None = None
        self._async_count = self._async_id = 0
        self.commands: list[int] = []  # every command processed, for tests

    # lifecycle --------------------------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def request_stop(self) -> None:
        self._stop.set()

    def join(self, timeout: float | None = None) -> None:
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    # registers --------------------------------------------------------------------------
    def _in_int(self, i: int) -> int:
        return int(self.c.register(f"input_int_register_{i + self.io}"))

    def _in_float(self, i: int, n: int = 1) -> np.ndarray:
        return np.array([self.c.register(f"input_double_register_{i + k + self.fo}")
                         for k in range(n)], dtype=np.float64)

    def _out_int(self, i: int, value: int) -> None:
        self.c.write_outputs({f"output_int_register_{i + self.io}": int(value)})

    def _out_floats(self, i: int, values: np.ndarray) -> None:
        self.c.write_outputs({f"output_double_register_{i + k + self.fo}": float(v)
                      for k, v in enumerate(values)})

    def _async_progress(self, value: int) -> None:
        self._async_count = (self._async_count + 1) % 128
        if value == 0:
            self._async_id = (self._async_id + 1) % 128
        reg = self._async_count * 65536 + self._async_id * 16777216
        if value >= 0:
            reg += min(value, 32767) + 32768
        self._out_int(2, reg)

    # main loop --------------------------------------------------------------------------
    def _main(self) -> None:
        error = ""
        try:
            self._async_progress(-1)
            self._out_int(0, READY)
            executing, keep_running = False, True
            while keep_running and not self._stop.is_set():
                self._wait_while_paused()
                cmd = self._in_int(0)
                if cmd == 0:
                    executing = False
                    self._out_int(0, READY)
                elif not executing:
                    keep_running = self._process(cmd)
                    executing = True
                time.sleep(SYNC_S)
        except ProgramError as exc:
            error = str(exc)
            log.warning("control script stopped: %s", error)
        finally:
            self._stop_async_move()
            self.c.program_ended(self, error)

    def _wait_while_paused(self) -> None:

        while self.c.runtime_state == RuntimeState.PAUSED and not self._stop.is_set():
            time.sleep(SYNC_S)

    def _process(self, cmd: int) -> bool:
        self.commands.append(cmd)
        if cmd in (MOVEJ, MOVEJ_IK, MOVEL, MOVEL_FK):
            self._move_cmd(cmd)
        elif cmd in (STOPL, STOPJ):
            self._stop_async_move()
        elif cmd == ZERO_FTSENSOR:
            self.c.zero_ft_sensor()
        elif cmd == 29:  # set_tcp
            self.c.set_tcp(self._in_float(0, 6))
        elif cmd == 31:  # protective_stop
            self.c.protective_stop()
        elif cmd == GET_IK_ARGS:  # get_inverse_kin(x, qnear, max errors): the controller's own DH IK
            self._out_floats(0, self._inverse_kin(self._in_float(0, 6), self._in_float(6, 6)))
        elif cmd == 40:  # get_tcp_offset
            self._out_floats(0, T_to_pose(self.c.T_flange_tcp))
        elif cmd in (43, 44):  # get_forward_kin (default / q, tcp)
            self._out_floats(0, self._fk(cmd))
        elif cmd == 47:  # is_steady
            self._out_int(1, int(np.allclose(self.c.state("actual_qd"), 0.0, atol=1e-4)))
        elif cmd == STOP_SCRIPT:
            return False
        elif cmd not in NO_OPS:
            raise ProgramError(f"emulator: control script command {cmd} is not emulated")
        self._out_int(0, DONE)
        return True

    def _inverse_kin(self, pose: np.ndarray, qnear: np.ndarray) -> np.ndarray:
        """The controller's IK: DH + damped least squares (`ik_dls`) from ``qnear``; a runtime
        error (the program ends) when there is no solution, as on the controller."""

        q = ik_dls(pose_to_T(pose), qnear, self.c.T_flange_tcp)
        if q is None:
            raise ProgramError(f"get_inverse_kin: no solution for p{pose.tolist()}")
        return q

    def _fk(self, cmd: int) -> np.ndarray:
        if cmd == 43:
            q, T_tcp = np.array(self.c.state("actual_q")), self.c.T_flange_tcp
        else:
            q, T_tcp = self._in_float(0, 6), pose_to_T(self._in_float(6, 6))
        return T_to_pose(fk_dh(q) @ T_tcp)

    # motions ----------------------------------------------------------------------------
    def _move_cmd(self, cmd: int) -> None:
        target = self._in_float(0, 6)
        speed, accel = self._in_float(6, 2)
        kind = "movej" if cmd in (MOVEJ, MOVEJ_IK) else "movel"
        if cmd == MOVEL_FK:
            target = T_to_pose(fk_dh(target) @ self.c.T_flange_tcp)
        elif cmd == MOVEJ_IK:
            solve = getattr(self.c.arm, "solve_ik", None)
            q = solve(pose_to_T(target), np.array(self.c.state("actual_q"))) if solve else None
            if q is None:
                raise ProgramError(f"get_inverse_kin: no solution for p{target.tolist()}")
            target = q
        self._stop_async_move()
        if self._in_int(1) == 1:
            self._async_progress(0)  # before "done", so a client never sees a stale status
            self._move_thread = threading.Thread(
                target=self._async_move, args=(kind, target, speed, accel), daemon=True)
            self._move_thread.start()
        else:
            self._move(kind, target, speed, accel)

    def _async_move(self, kind: str, target: np.ndarray, speed: float, accel: float) -> None:
        try:
            self._move(kind, target, speed, accel)
        except ProgramError as exc:
            self.c.messages.append(str(exc))
            self._stop.set()
        self._async_progress(-1)

    def _move(self, kind: str, target: np.ndarray, speed: float, accel: float) -> None:
        """One URScript movej/movel: resumes after a pause, raises on a motion fault."""

        while not self._stop.is_set():
            result = self.c.execute_move(kind, target, speed, accel)
            if result.ok:
                return
            if self.c.runtime_state == RuntimeState.PAUSED:
                self._wait_while_paused()
                continue
            if result.failure in (MotionFailure.STOPPED, MotionFailure.PROTECTIVE_STOP):
                return
            raise ProgramError(f"{kind}: {result.failure}: {result.message}")

    def _stop_async_move(self) -> None:
        thread = self._move_thread
        if thread is not None and thread.is_alive():
            self.c.arm.stop()
            thread.join(timeout=10.0)
        self._move_thread = None


class ScriptServer(TcpService):
    """The controller's script port: runs ur_rtde's control script, logs anything else."""

    name = "ur-script"

    def __init__(self, controller: ScriptHost, host: str, port: int = 30003) -> None:
        super().__init__(host, port)
        self.controller = controller
        self.programs: list[str] = []  # every program received, for tests

    def handle(self, conn: socket.socket) -> None:
        buffer = ""
        while True:
            chunk = conn.recv(65536)
            if not chunk:
                return
            buffer += chunk.decode("utf-8", "replace")
            while (end := _program_end(buffer)) is not None:
                self._run(buffer[:end])
                buffer = buffer[end:]

    def _run(self, text: str) -> None:
        self.programs.append(text)
        offsets = parse_control_script(text)
        if offsets is None:
            first = text.strip().splitlines()[0] if text.strip() else ""
            log.warning("script port: program %r is not ur_rtde's control script; not run", first)
            self.controller.messages.append(f"program not emulated: {first}")
            return
        self.controller.run_program(ControlScript(self.controller, *offsets))


def _program_end(text: str) -> int | None:
    """Index just past the first complete top-level program in ``text`` (or None)."""
    start = re.search(r"^(def|sec) \w+\(\):", text, re.MULTILINE)
    if start is None:
        return None
    end = re.compile(r"^end[ \t]*(\n|$)", re.MULTILINE).search(text, start.end())
    return None if end is None else end.end()

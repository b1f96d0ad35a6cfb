"""`Robotiq3F`: the Robotiq 3-Finger gripper over Modbus TCP, implementing `twin.robot.interface.Gripper`.

Protocol (../../shared/FACTS.md): FC16 "write multiple registers" from address 0 carries the
request image (8 registers, `hardware.drivers.robotiq_registers.encode_request`); FC04 "read input
registers" from address 0 returns the status image (8 registers); the device refreshes its
registers at 100 Hz. Writes replace the request bytes, so the driver keeps the last request it
sent (seeded from the gripper's status on connect, so connecting never resets an active gripper)
and changes only the fields a command concerns.

Timing: every Modbus transaction is bounded by ``timeout_s`` of the config (no retries), every
wait by the caller's ``timeout_s`` plus at most one transaction. A lost link raises
`GripperConnectionError`; a command is validated before any packet goes out (`MotionRejected`).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace

from pymodbus.client import ModbusTcpClient
from pymodbus.exceptions import ModbusException

from hardware.drivers.robotiq_registers import (
    BLOCKING_FAULTS,
    STATUS_REGISTER_COUNT,
    RobotiqRequest,
    decode_status,
    describe_fault,
    encode_request,
)
from twin.errors import ClutterNavError, LinkError, UsageError
from twin.robot.interface import (
    GripperCommand,
    GripperMode,
    GripperStatus,
    MotionStatus,
    check_timeout,
    check_wait,
    parse_mode,
)


class GripperError(ClutterNavError, RuntimeError):
    """Base class of the gripper driver's runtime errors."""


class GripperConnectionError(GripperError, LinkError):
    """The Modbus link is down, refused, or did not answer within the timeout."""


class GripperTimeoutError(GripperError, TimeoutError):
    """The gripper did not reach the awaited state in time."""


class GripperActivationTimeout(GripperTimeoutError):
    """The gripper never finished activating (gIMC stayed below 3)."""


class GripperFaultError(GripperError):
    """The gripper reports a fault (gFLT) that blocks the command."""

    def __init__(self, code: int, status: GripperStatus, what: str) -> None:
        super().__init__(f"{what}: gripper fault {describe_fault(code)}")
        self.code = code
        self.status = status


@dataclass(frozen=True)
class Robotiq3FConfig:
    """Where the gripper is and how patiently to talk to it (s, Hz)."""

    host: str
    port: int = 502
    unit_id: int = 2  # Robotiq's default; the gripper itself seems not to check it
    timeout_s: float = 1.0  # per Modbus transaction (connect, write or read)
    poll_hz: float = 50.0  # status polling rate while waiting (the device updates at 100 Hz)

    def __post_init__(self) -> None:
        if not isinstance(self.host, str) or not self.host:
            raise UsageError(f"gripper host must be a non-empty string, got {self.host!r}")
        if not isinstance(self.port, int) or not 1 <= self.port <= 65535:
            raise UsageError(f"gripper port must be an integer in 1..65535, got {self.port!r}")
        if not isinstance(self.unit_id, int) or not 0 <= self.unit_id <= 247:
            raise UsageError(f"Modbus unit id must be an integer in 0..247, got {self.unit_id!r}")
        if not (math.isfinite(self.timeout_s) and 0.0 < self.timeout_s <= 60.0):
            raise UsageError(f"timeout_s must be in (0, 60] s, got {self.timeout_s!r}")
        if not (math.isfinite(self.poll_hz) and 1.0 <= self.poll_hz <= 1000.0):
            raise UsageError(f"poll_hz must be in [1, 1000] Hz, got {self.poll_hz!r}")


STATUS_LOG_MAX = 200_000  # polls kept (about half an hour at 100 Hz)


class Robotiq3F:
    """The 3F gripper driver. Thread-safe: one lock serialises the Modbus transactions."""

    def __init__(self, config: Robotiq3FConfig) -> None:
        # every status poll of a wait: (monotonic s, requested position, requested speed, finger A
        # position), what `hardware.episode.gripper_speed` identifies the finger speed from
        self.status_log: deque[tuple[float, int, int, int]] = deque(maxlen=STATUS_LOG_MAX)
        self.config = config
        self._client = ModbusTcpClient(
            config.host, port=config.port, timeout=config.timeout_s, retries=0
        )
        self._io = threading.Lock()
        self._request = RobotiqRequest()
        self._seeded = False

    # -- link ---------------------------------------------------------------------------------
    def connect(self) -> GripperStatus:
        """Open the link and seed the request image from the gripper's status (no write)."""
        with self._io:
            if not self._client.connect():
                c = self.config
                raise GripperConnectionError(
                    f"cannot connect to the gripper at {c.host}:{c.port} within {c.timeout_s} s"
                )
        status = self.status()
        self._request = RobotiqRequest(
            activate=status.activated,
            mode=status.mode,
            go_to=status.go_to,
            position=status.position_request,
        )
        self._seeded = True
        return status

    def close(self) -> None:
        with self._io:
            self._client.close()

    def __enter__(self) -> Robotiq3F:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _transact(self, what: str, call: Callable[[], object]) -> object:
        c = self.config
        with self._io:
            try:
                rr = call()
            except (ModbusException, OSError) as exc:
                self._client.close()
                raise GripperConnectionError(
                    f"gripper {what} to {c.host}:{c.port} failed: {exc}"
                ) from exc
        if rr is None:
            raise GripperConnectionError(f"gripper {what} to {c.host}:{c.port}: no answer")
        if rr.isError():  # type: ignore[attr-defined]
            raise GripperError(f"gripper {what} to {c.host}:{c.port} refused: {rr}")
        return rr

    def _write(self, req: RobotiqRequest) -> None:
        regs = encode_request(req)
        uid = self.config.unit_id
        self._transact("write", lambda: self._client.write_registers(0, regs, device_id=uid))
        self._request = req

    def _ensure_seeded(self) -> None:
        """Never build a request before knowing the device's state (see `connect`)."""
        if not self._seeded:
            self.connect()

    def status(self) -> GripperStatus:
        """Read and decode the 8 status registers (FC04 from address 0)."""
        uid = self.config.unit_id
        rr = self._transact(
            "read",
            lambda: self._client.read_input_registers(
                0, count=STATUS_REGISTER_COUNT, device_id=uid
            ),
        )
        return decode_status(rr.registers)  # type: ignore[attr-defined]

    @property
    def last_request(self) -> RobotiqRequest:
        """The request image the driver last wrote (or seeded from the status)."""
        return self._request

    # -- waiting ------------------------------------------------------------------------------
    def _wait(
        self,
        done: Callable[[GripperStatus], bool],
        timeout_s: float,
        what: str,
        raise_faults: bool = True,
    ) -> tuple[GripperStatus, bool]:
        """Poll the status at ``poll_hz`` until ``done`` or the deadline; raise on a blocking
        fault (unless ``raise_faults`` is False). Returns (last status, reached)."""
        deadline = time.monotonic() + timeout_s
        period = 1.0 / self.config.poll_hz
        while True:
            st = self.status()
            self.status_log.append((time.monotonic(), self._request.position[0], self._request.speed[0],
                                    st.position[0]))
            if raise_faults and st.fault in BLOCKING_FAULTS:
                raise GripperFaultError(st.fault, st, what)
            if done(st):
                return st, True
            left = deadline - time.monotonic()
            if left <= 0.0:
                return st, False
            time.sleep(min(period, left))

    # -- twin.robot.interface.Gripper ----------------------------------------------------------------
    def activate(self, timeout_s: float = 5.0) -> GripperStatus:
        """Reset (rACT = 0, awaited until gACT reads 0) then activate (rACT = 1) and wait for
        gIMC = 3. An already activated, fault-free gripper is left as it is."""
        timeout_s = check_timeout(timeout_s)
        self._ensure_seeded()
        st = self.status()
        if st.ready and st.fault == 0 and self._request.activate:
            return st
        t0 = time.monotonic()
        mode = self._request.mode
        self._write(RobotiqRequest(mode=mode))
        self._wait(lambda s: not s.activated, timeout_s, "gripper reset", raise_faults=False)
        self._write(RobotiqRequest(activate=True, mode=mode))
        left = max(timeout_s - (time.monotonic() - t0), 1e-3)
        # A fault counts once the status shows the new activation (gACT = 1): an image from
        # before the request (the 100 Hz refresh) may still carry the fault the reset cleared.
        st, ok = self._wait(lambda s: s.ready or (s.activated and s.fault in BLOCKING_FAULTS), left,
                            "gripper activation", raise_faults=False)
        if st.fault in BLOCKING_FAULTS and st.activated:
            raise GripperFaultError(st.fault, st, "gripper activation")
        if not ok:
            raise GripperActivationTimeout(
                f"gripper did not finish activating within {timeout_s} s "
                f"(gACT={int(st.activated)}, gIMC={st.init_status}, fault "
                f"{describe_fault(st.fault)})"
            )
        return st

    def set_mode(self, mode: GripperMode | str, timeout_s: float = 5.0) -> GripperStatus:
        """Request ``mode`` (rMOD with rGTO = 1, the fingers keep their requested position) and
        wait until gMOD reports it with gIMC = 3."""
        m = parse_mode(mode)
        timeout_s = check_timeout(timeout_s)
        self._ensure_seeded()
        self._write(replace(self._request, mode=m, go_to=True))
        st, ok = self._wait(lambda s: s.mode == m and s.init_status == 3, timeout_s, "mode change")
        if not ok:
            raise GripperTimeoutError(
                f"gripper did not reach mode {m.name.lower()} within {timeout_s} s "
                f"(gMOD={st.mode.name.lower()}, gIMC={st.init_status})"
            )
        return st

    def move(
        self,
        position: int,
        speed: int = 255,
        force: int = 150,
        wait: bool = True,
        timeout_s: float = 5.0,
    ) -> GripperStatus:
        """Send one go-to (all fingers, rICF = 0). With ``wait``: block until the gripper echoes
        the request and its fingers stopped (gSTA != 0), or ``timeout_s``; return that status."""
        cmd = GripperCommand(position, speed, force)  # MotionRejected before any packet
        timeout_s = check_timeout(timeout_s)
        check_wait(wait)
        p, v, f = int(cmd.position), int(cmd.speed), int(cmd.force)
        self._ensure_seeded()
        r = self._request
        self._write(
            replace(
                r,
                go_to=True,
                individual_fingers=False,
                position=(p, p, p, r.position[3]),
                speed=(v, v, v, r.speed[3]),
                force=(f, f, f, r.force[3]),
            )
        )
        if not wait:
            return self.status()

        def stopped(s: GripperStatus) -> bool:
            return s.go_to and s.position_request[0] == p and s.motion != MotionStatus.MOVING

        st, _ = self._wait(stopped, timeout_s, "gripper move")
        return st

"""`KinematicGripperEmulator`: a faithful emulator of the Robotiq 3F's externally visible
behaviour, without physics — a stand-in backend for the Modbus server where the twin's
`SimGripper` is not wanted (protocol tests, benchmarks).

What it reproduces (register semantics of ../../../shared/FACTS.md):
    * activation: rACT rising edge -> gACT = 1, gIMC = 1 for ``activation_s``, fingers open,
      then gIMC = 3; reset (rACT = 0) -> gACT = 0, gIMC = 0;
    * mode change: gIMC = 2 for ``mode_change_s``, then gMOD = the new mode and gIMC = 3;
    * commands before activation -> gFLT 0x07; during activation / mode change they are held
      and gFLT reads 0x05 / 0x06 until they run;
    * fingers A, B, C move at the commanded speed, speed byte s -> 22 + 88 s / 255 mm/s of
      fingertip travel, ``stroke_m`` of travel for positions 0 -> 255; each reports gDTx = 3 at
      the request, or gDTx = 2 when closing onto an object of width ``object_width_m`` (the
      opening is modelled as ``2 stroke_m (1 - p / 255)``); gSTA 0 / 1 / 2 / 3 as on the device;
    * finger current: 0 idle, a small constant while moving, the force byte while squeezing.
Durations and stroke are chosen values (*unverified* for the real device). Time comes from
``clock`` (s, monotonic), so the state at a given clock reading is deterministic.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from hardware.drivers.robotiq_registers import BLOCKING_FAULTS, FaultCode
from twin.errors import UsageError
from twin.robot.interface import (
    GripperCommand,
    GripperMode,
    GripperStatus,
    MotionStatus,
    ObjectDetection,
    check_timeout,
    check_wait,
    parse_mode,
)

MOVING_CURRENT = 8  # current byte while a finger moves freely (illustrative)
SCISSOR_BY_MODE = {  # scissor-axis position per mode (illustrative, unverified)
    GripperMode.BASIC: 137,
    GripperMode.PINCH: 255,
    GripperMode.WIDE: 0,
    GripperMode.SCISSOR: 137,
}


@dataclass(frozen=True)
class KinematicGripperConfig:
    activation_s: float = 1.0  # s, rACT edge -> gIMC = 3 (chosen)
    mode_change_s: float = 0.5  # s, gIMC = 2 duration (chosen)
    stroke_m: float = 0.0775  # m of fingertip travel for 0 -> 255 (half a 155 mm opening)
    object_width_m: float | None = None  # m, an object between the fingers, or None
    speed_m_s: tuple[float, float] = (0.022, 0.110)  # fingertip speed at speed bytes 0 and 255 (injectable truth)

    def __post_init__(self) -> None:
        for name in ("activation_s", "mode_change_s"):
            if not 0.0 <= getattr(self, name) <= 60.0:
                raise UsageError(f"{name} must be in [0, 60] s, got {getattr(self, name)!r}")
        if not 0.005 <= self.stroke_m <= 0.5:
            raise UsageError(f"stroke_m must be in [0.005, 0.5] m, got {self.stroke_m!r}")
        lo, hi = self.speed_m_s
        if not 0.001 <= lo <= hi <= 1.0:
            raise UsageError(f"speed_m_s must be 0.001 <= slow <= fast <= 1 m/s, got {self.speed_m_s!r}")


class KinematicGripperEmulator:
    """Implements `twin.robot.interface.Gripper` (``timeout_s=0`` = start and return at once)."""

    def __init__(
        self,
        config: KinematicGripperConfig | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config or KinematicGripperConfig()
        self._clock = clock
        self._t = clock()
        self._width = self.config.object_width_m
        self._act = False
        self._imc = 0
        self._phase_end = 0.0
        self._mode = GripperMode.BASIC
        self._next_mode = GripperMode.BASIC
        self._go = False
        self._pending = False
        self._cmd = GripperCommand(0, 0, 0)
        self._pos = [0.0, 0.0, 0.0]  # fingers A, B, C
        self._det = [int(ObjectDetection.MOVING)] * 3
        self._fault = 0

    # -- test hooks ----------------------------------------------------------------------------
    def set_object_width(self, width_m: float | None) -> None:
        """Put an object of ``width_m`` between the fingers (None: nothing, e.g. it slipped)."""
        if width_m is not None and not 0.0 <= width_m <= 2 * self.config.stroke_m:
            raise UsageError(f"object width must be in [0, {2 * self.config.stroke_m}] m")
        self._advance()
        self._width = width_m
        if self._go and self._imc == 3:
            self._det = [int(ObjectDetection.MOVING)] * 3  # fingers re-evaluate

    def inject_fault(self, code: int) -> None:
        """Report gFLT = ``code``; a blocking fault also freezes the fingers until a reset."""
        self._advance()
        self._fault = int(code)

    def reset(self) -> None:
        """rACT = 0: deactivate, clear the fault, hold the fingers where they are."""
        self._advance()
        self._act, self._imc, self._go, self._pending, self._fault = False, 0, False, False, 0

    def stop(self) -> None:
        """rGTO = 0: the fingers stop where they are."""
        self._advance()
        self._go = False

    # -- twin.robot.interface.Gripper ----------------------------------------------------------------
    def activate(self, timeout_s: float = 5.0) -> GripperStatus:
        check_timeout(timeout_s)
        self._advance()
        if not self._act or self._fault:
            self._act, self._imc, self._fault, self._go = True, 1, 0, False
            self._next_mode = self._mode
            self._phase_end = self._t + self.config.activation_s
        return self._wait_until(lambda s: s.ready, timeout_s)

    def set_mode(self, mode: GripperMode | str, timeout_s: float = 5.0) -> GripperStatus:
        m = parse_mode(mode)
        check_timeout(timeout_s)
        self._advance()
        if not self._act:
            self._fault = int(FaultCode.ACTIVATION_BIT_NOT_SET)
        elif m != self._next_mode:
            if self._imc == 3:
                self._imc, self._phase_end = 2, self._t + self.config.mode_change_s
            self._next_mode = m
        return self._wait_until(lambda s: s.mode == m and s.init_status == 3, timeout_s)

    def move(
        self,
        position: int,
        speed: int = 255,
        force: int = 150,
        wait: bool = True,
        timeout_s: float = 5.0,
    ) -> GripperStatus:
        cmd = GripperCommand(position, speed, force)
        check_timeout(timeout_s)
        check_wait(wait)
        self._advance()
        self._cmd = cmd
        if not self._act:
            self._fault = int(FaultCode.ACTIVATION_BIT_NOT_SET)
        elif self._imc != 3:
            self._pending = True
            self._fault = int(
                FaultCode.ACTIVATION_DELAYED if self._imc == 1 else FaultCode.MODE_CHANGE_DELAYED
            )
        else:
            self._start_move()
        if not wait:
            return self.status()
        return self._wait_until(lambda s: s.motion != MotionStatus.MOVING, timeout_s)

    def status(self) -> GripperStatus:
        self._advance()
        det = (*self._det, int(ObjectDetection.AT_REQUEST))
        if not self._go or self._imc != 3:
            motion = MotionStatus.MOVING  # gSTA and gDTx are only meaningful with gGTO = 1: 0
            det = (0, 0, 0, 0)
        elif any(d == ObjectDetection.MOVING for d in self._det):
            motion = MotionStatus.MOVING
        elif all(d == ObjectDetection.AT_REQUEST for d in self._det):
            motion = MotionStatus.AT_REQUEST
        elif all(d != ObjectDetection.AT_REQUEST for d in self._det):
            motion = MotionStatus.ALL_STOPPED_EARLY
        else:
            motion = MotionStatus.SOME_STOPPED_EARLY
        squeeze = int(self._cmd.force)
        cur = [
            squeeze if d == ObjectDetection.CONTACT_CLOSING and self._go
            else MOVING_CURRENT if d == ObjectDetection.MOVING and self._go and self._imc == 3
            else 0
            for d in self._det
        ]
        scissor = SCISSOR_BY_MODE[self._mode]
        req = int(self._cmd.position)
        return GripperStatus(
            activated=self._act,
            mode=self._mode,
            go_to=self._go,
            init_status=self._imc,
            motion=motion,
            detection=det,  # type: ignore[arg-type]
            fault=self._fault,
            position_request=(req, req, req, scissor),
            position=(*(round(p) for p in self._pos), scissor),  # type: ignore[arg-type]
            current=(cur[0], cur[1], cur[2], 0),
        )

    # -- internals -----------------------------------------------------------------------------
    def _start_move(self) -> None:
        self._go, self._pending = True, False
        if self._fault in (FaultCode.ACTIVATION_DELAYED, FaultCode.MODE_CHANGE_DELAYED):
            self._fault = 0
        self._det = [int(ObjectDetection.MOVING)] * 3

    def _wait_until(self, done: Callable[[GripperStatus], bool], timeout_s: float) -> GripperStatus:
        deadline = self._clock() + max(float(timeout_s), 0.0)
        st = self.status()
        while not done(st) and self._clock() < deadline:
            time.sleep(0.002)
            st = self.status()
        return st

    def _advance(self) -> None:
        """Integrate the state from the last reading of the clock to now."""
        now = self._clock()
        dt, self._t = max(now - self._t, 0.0), now
        if self._imc in (1, 2) and now >= self._phase_end:
            if self._imc == 1:
                self._pos = [0.0, 0.0, 0.0]  # activation opens the fingers
            self._imc, self._mode = 3, self._next_mode
            dt = now - self._phase_end
            if self._pending:
                self._start_move()
        if self._imc != 3 or not self._go or self._fault in BLOCKING_FAULTS:
            return
        c = self.config
        lo, hi = c.speed_m_s
        speed_m_s = lo + (hi - lo) * int(self._cmd.speed) / 255.0
        step = speed_m_s / c.stroke_m * 255.0 * dt  # position units this interval
        target = float(self._cmd.position)
        contact = None if self._width is None else 255.0 * (1.0 - self._width / (2 * c.stroke_m))
        for k in range(3):
            p = self._pos[k]
            if contact is not None and p <= contact < target:  # closing onto the object
                if p + step >= contact:
                    self._pos[k], self._det[k] = contact, int(ObjectDetection.CONTACT_CLOSING)
                    continue
            if abs(target - p) <= step:
                self._pos[k], self._det[k] = target, int(ObjectDetection.AT_REQUEST)
            else:
                self._pos[k] = p + step * (1.0 if target > p else -1.0)
                self._det[k] = int(ObjectDetection.MOVING)

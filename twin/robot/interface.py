"""The sim/real action interface: what the removal skill may ask of an arm and a gripper.

Everything here is free of MuJoCo types so that the hardware bridge (ur_rtde, Modbus) and the
twin (`SimArm`, `SimGripper`) implement the same two small protocols.

Arm conventions (Universal Robots'):
    * joint vector ``q``: 6 floats in rad, order shoulder_pan, shoulder_lift, elbow, wrist_1,
      wrist_2, wrist_3;
    * pose ``[x, y, z, rx, ry, rz]``: the TCP in the robot *base* frame, metres, and an axis-angle
      rotation vector (rad) — what the controller's ``get_actual_tcp_pose()`` reports;
    * ``move_l``: straight TCP line with a trapezoidal speed profile, defaults 0.25 m/s, 1.2 m/s²;
    * ``move_j``: joint-space interpolation, defaults 1.05 rad/s, 1.4 rad/s²;
    * ``move_until_contact``: a ``move_l`` guarded by the external TCP force (UR's
      ``moveUntilContact`` with a threshold in N); how it ended is a `Guarded` outcome.

Gripper conventions (Robotiq 3-Finger, Modbus register semantics):
    * ``position``, ``speed``, ``force``: integers 0–255 (0 = open, 255 = closed; speed 0–255 ≈
      22–110 mm/s; force 0–255 ≈ 15–60 N);
    * ``status()`` returns what the input (status) registers report, decoded.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, StrEnum
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from twin.errors import MotionRejected as MotionRejected  # re-exported: its home was here

FloatArray = NDArray[np.float64]

# UR defaults and limits (UR5e manual / ur_rtde defaults; see ../shared/FACTS.md).
DEFAULT_JOINT_SPEED = 1.05  # rad/s
DEFAULT_JOINT_ACCEL = 1.4  # rad/s^2
DEFAULT_TOOL_SPEED = 0.25  # m/s
DEFAULT_TOOL_ACCEL = 1.2  # m/s^2
MAX_JOINT_SPEED = float(np.pi)  # rad/s: 180 deg/s on every UR5e joint (datasheet; the one joint speed limit)
MAX_JOINT_ACCEL = 40.0  # rad/s^2 (ur_rtde's accepted maximum; UR publishes none)
MAX_TOOL_SPEED = 3.0  # m/s (ur_rtde's accepted maximum for moveL)
MAX_TOOL_ACCEL = 80.0  # m/s^2 (ur_rtde's accepted maximum for moveL)
DEFAULT_CONTACT_FORCE = 15.0  # N, resisting force that ends a guarded move (ours; UR's tool_contact has its own)
# N: the largest threshold the command line accepts: the Robotiq 3F's strongest grip (force 255 ≈ 60 N,
# /work/shared/FACTS.md). A descent that presses harder than the gripper can hold only crushes the pile.
MAX_CONTACT_FORCE = 60.0

JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)


class MotionFailure(StrEnum):
    """Why a motion was not (fully) executed. Values are stable strings for JSON."""

    UNREACHABLE = "unreachable"  # IK cannot reach the target (workspace, singularity)
    JOINT_LIMIT = "joint_limit"  # the path needs a joint beyond its limit
    COLLISION = "collision"  # the path would collide, or a collision occurred while moving
    INVALID_ARGUMENT = "invalid_argument"  # speed/accel/pose outside what the controller accepts
    PROTECTIVE_STOP = "protective_stop"  # the controller stopped the arm
    CONNECTION = "connection"  # the link to the controller was lost or timed out
    STOPPED = "stopped"  # stop() was called during the motion


class Guarded(StrEnum):
    """How a guarded move (``move_until_contact``) that started moving ended. Values are stable
    strings for JSON. The twin (`twin.robot.guarded`) and the real driver (`URArm`) return the
    same one for the same situation (`tests/test_guarded_outcomes.py`).

    * ``CONTACT``: the resisting force on the tool reached the requested threshold; the arm then
      moved back to where that contact began. ``ok``.
    * ``ARRIVED``: the goal was reached without that force. ``ok``.
    * ``HELD_UP``: the arm stopped short of the goal without the force on the tool — a link or
      the palm resting on something (a collision: a protective stop on a real controller), or a
      path that could not be followed (unreachable). Not ``ok``; ``failure`` says which.
    * ``BACKOFF_FAILED``: contact at the force, but the move back to the first contact failed:
      the tool may still be pressing on what it met. Not ``ok``; ``failure`` is the back-off's.
    """

    CONTACT = "contact"
    ARRIVED = "arrived"
    HELD_UP = "held_up"
    BACKOFF_FAILED = "backoff_failed"


@dataclass(frozen=True)
class MotionResult:
    """Outcome of one `move_j` / `move_l` / `move_until_contact`. ``ok`` is True iff the motion
    ended as asked: the target reached or, for a guarded move, contact at the requested force.

    ``duration_s`` is the motion's duration in robot time (simulated or real), ``message`` says
    what happened in words. ``guarded`` is how a guarded move that started moving ended (None
    for the others, and for a guarded move refused before it moved).
    """

    ok: bool
    failure: MotionFailure | None = None
    duration_s: float = 0.0
    message: str = ""
    guarded: Guarded | None = None

    @property
    def contact(self) -> bool:
        """A guarded move met the requested force (and then backed off, or failed to)."""
        return self.guarded in (Guarded.CONTACT, Guarded.BACKOFF_FAILED)

    @staticmethod
    def success(duration_s: float) -> MotionResult:
        return MotionResult(True, None, duration_s, "")

    @staticmethod
    def failed(failure: MotionFailure, message: str, duration_s: float = 0.0) -> MotionResult:
        return MotionResult(False, failure, duration_s, message)

    @staticmethod
    def guarded_end(end: Guarded, duration_s: float, message: str = "",
                    failure: MotionFailure | None = None) -> MotionResult:
        """A guarded move's result: ``ok`` for `Guarded.CONTACT` and `Guarded.ARRIVED`."""
        ok = end in (Guarded.CONTACT, Guarded.ARRIVED)
        return MotionResult(ok, None if ok else failure, duration_s, message, end)


def check_joints(q: object, what: str = "move_j") -> FloatArray:
    """``q`` as 6 finite joint angles (rad), or `MotionRejected` saying what was wrong."""
    return _six_finite(q, f"{what} needs 6 finite joint angles (rad)")


def check_pose(pose: object, what: str = "move_l") -> FloatArray:
    """``pose`` as UR's ``[x, y, z, rx, ry, rz]`` (m, rotation vector rad), or `MotionRejected`."""
    return _six_finite(pose, f"{what} needs a pose [x, y, z, rx, ry, rz] of 6 finite numbers")


def _six_finite(value: object, need: str) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        arr = np.full(0, np.nan)
    if arr.shape != (6,) or not np.all(np.isfinite(arr)):
        raise MotionRejected(f"{need}, got {value!r}")
    return arr


def _finite_number(value: object) -> bool:
    """A real, finite number (a bool is a caller's mistake, not 0 or 1)."""
    return (isinstance(value, int | float | np.floating) and not isinstance(value, bool)
            and bool(np.isfinite(value)))


def check_speed(speed: float, accel: float, joint_space: bool) -> None:
    """Speed and acceleration in (0, max] — the joint maxima (rad/s, rad/s²) for a joint move, the
    tool maxima (m/s, m/s²) for a line — or `MotionRejected`."""
    vmax, amax, unit = ((MAX_JOINT_SPEED, MAX_JOINT_ACCEL, "rad") if joint_space
                        else (MAX_TOOL_SPEED, MAX_TOOL_ACCEL, "m"))
    for name, value, cap, per in (("speed", speed, vmax, "/s"), ("acceleration", accel, amax, "/s²")):
        if not (_finite_number(value) and 0 < value <= cap):
            raise MotionRejected(f"{name} {value!r} {unit}{per} outside (0, {cap}]")


def check_contact_force(force: float) -> None:
    """The guarded move's threshold must be a positive, finite force (N)."""
    if not (_finite_number(force) and force > 0):
        raise MotionRejected(f"contact force threshold must be a positive number of newtons, got {force!r}")


@runtime_checkable
class Arm(Protocol):
    """A UR-style arm. Blocking motions; they return a typed `MotionResult` instead of raising
    when the motion cannot be executed, and raise `MotionRejected` for invalid arguments."""

    def move_j(
        self,
        q: FloatArray | list[float],
        speed: float = DEFAULT_JOINT_SPEED,
        accel: float = DEFAULT_JOINT_ACCEL,
    ) -> MotionResult: ...

    def move_l(
        self,
        pose: FloatArray | list[float],
        speed: float = DEFAULT_TOOL_SPEED,
        accel: float = DEFAULT_TOOL_ACCEL,
    ) -> MotionResult: ...

    def move_until_contact(
        self,
        pose: FloatArray | list[float],
        speed: float = DEFAULT_TOOL_SPEED,
        accel: float = DEFAULT_TOOL_ACCEL,
        force: float = DEFAULT_CONTACT_FORCE,
    ) -> MotionResult:
        """A ``move_l`` toward ``pose`` that ends early when the external force on the tool
        opposing the motion reaches ``force`` (N, > 0); the arm then returns to the point where
        that contact began (UR's ``moveUntilContact``). ``guarded`` says how it ended
        (`Guarded`: contact, arrived, held up, back-off failed); ``ok`` for the first two."""
        ...

    def stop(self) -> None: ...

    def actual_q(self) -> FloatArray: ...

    def actual_tcp_pose(self) -> FloatArray: ...


class GripperMode(IntEnum):
    """Robotiq 3F operation modes (rMOD / gMOD)."""

    BASIC = 0
    PINCH = 1
    WIDE = 2
    SCISSOR = 3


class ObjectDetection(IntEnum):
    """Per-finger gDTx values of the Robotiq 3F status registers."""

    MOVING = 0  # finger in motion towards the requested position (no object detected)
    CONTACT_OPENING = 1  # stopped by contact while opening
    CONTACT_CLOSING = 2  # stopped by contact while closing (an object is held)
    AT_REQUEST = 3  # reached the requested position (no object)


class MotionStatus(IntEnum):
    """gSTA of the Robotiq 3F."""

    MOVING = 0
    SOME_STOPPED_EARLY = 1  # one or two fingers stopped before the requested position
    ALL_STOPPED_EARLY = 2  # all fingers stopped before the requested position
    AT_REQUEST = 3  # all fingers reached the requested position


@dataclass(frozen=True)
class GripperStatus:
    """The Robotiq 3F status registers, decoded. Per-finger tuples are ordered (A, B, C, S),
    S being the scissor axis."""

    activated: bool  # gACT
    mode: GripperMode  # gMOD
    go_to: bool  # gGTO
    init_status: int  # gIMC: 0 reset, 1 activating, 2 mode change, 3 ready
    motion: MotionStatus  # gSTA
    detection: tuple[int, int, int, int]  # gDTA, gDTB, gDTC, gDTS (ObjectDetection values)
    fault: int = 0  # gFLT
    position_request: tuple[int, int, int, int] = (0, 0, 0, 0)  # echo of the request, 0-255
    position: tuple[int, int, int, int] = (0, 0, 0, 0)  # actual finger positions, 0-255
    current: tuple[int, int, int, int] = (0, 0, 0, 0)  # finger currents, 0-255

    @property
    def ready(self) -> bool:
        return self.activated and self.init_status == 3

    @property
    def object_held(self) -> bool:
        """True when at least two fingers (pinch: A against B/C) stopped on contact while
        closing — the gripper's own object detection."""
        closing = [d == ObjectDetection.CONTACT_CLOSING for d in self.detection[:3]]
        return sum(closing) >= 2


@dataclass(frozen=True)
class GripperCommand:
    """One request (rPRA / rSPA / rFRA), all on Robotiq's 0–255 scales."""

    position: int
    speed: int = 255
    force: int = 150

    def __post_init__(self) -> None:
        for name in ("position", "speed", "force"):
            value = getattr(self, name)
            if not isinstance(value, int | np.integer) or not 0 <= int(value) <= 255:
                raise MotionRejected(f"gripper {name} must be an integer in 0..255, got {value!r}")


@runtime_checkable
class Gripper(Protocol):
    """A Robotiq-3F-style gripper. `move` blocks until the fingers stop (or ``timeout_s``)
    when ``wait`` is True and returns the status then."""

    def activate(self, timeout_s: float = 5.0) -> GripperStatus: ...

    def set_mode(self, mode: GripperMode | str, timeout_s: float = 5.0) -> GripperStatus: ...

    def move(
        self,
        position: int,
        speed: int = 255,
        force: int = 150,
        wait: bool = True,
        timeout_s: float = 5.0,
    ) -> GripperStatus: ...

    def status(self) -> GripperStatus: ...


def check_timeout(timeout_s: float) -> float:
    """A gripper wait bound: a finite number of seconds ≥ 0 (0: do not wait, report the status
    now — what the Modbus server asks of its backend), or `MotionRejected`."""
    if not (_finite_number(timeout_s) and timeout_s >= 0):
        raise MotionRejected(f"timeout_s must be a finite number of seconds >= 0, got {timeout_s!r}")
    return float(timeout_s)


def check_wait(wait: object) -> bool:
    """``wait`` must be a bool (a truthy string is a caller's mistake), or `MotionRejected`."""
    if not isinstance(wait, bool | np.bool_):
        raise MotionRejected(f"wait must be True or False, got {wait!r}")
    return bool(wait)


def parse_mode(mode: GripperMode | str) -> GripperMode:
    """Accept a `GripperMode` or its name (``"pinch"``) and return the enum."""
    if isinstance(mode, GripperMode):
        return mode
    try:
        return GripperMode[str(mode).upper()]
    except KeyError:
        allowed = ", ".join(m.name.lower() for m in GripperMode)
        raise MotionRejected(f"unknown gripper mode {mode!r}; allowed: {allowed}") from None

"""Robotiq 3-Finger register codec: request/status bytes <-> 16-bit Modbus registers (no I/O).

The gripper exposes 16 request bytes (written with FC16 from register 0) and 16 status bytes
(read with FC04 from register 0). Two bytes share one register, the *lower* byte index in the
*high* byte::

    register[k] = (byte[2k] << 8) | byte[2k + 1]

Request bytes (``r*``): 0 = rACT (bit 0) | rMOD (bits 1-2) | rGTO (bit 3) | rATR (bit 4);
1 = rGLV (bit 0) | rICF (bit 2) | rICS (bit 3); 2 reserved; then (position, speed, force) for
finger A (or all fingers), B, C and the scissor axis S in bytes 3-5, 6-8, 9-11, 12-14.

Status bytes (``g*``): 0 = gACT (bit 0) | gMOD (1-2) | gGTO (3) | gIMC (4-5) | gSTA (6-7);
1 = gDTA | gDTB << 2 | gDTC << 4 | gDTS << 6; 2 = gFLT; then (position request echo, position,
current) for A, B, C, S in bytes 3-5, 6-8, 9-11, 12-14. All per-finger values are 0-255
(0 = open, 255 = closed). Source: ../../shared/FACTS.md, "Robotiq 3-Finger".
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum

from twin.errors import UsageError
from twin.robot.interface import GripperMode, GripperStatus, MotionStatus

REQUEST_REGISTER_COUNT = 8  # 16 request bytes
STATUS_REGISTER_COUNT = 8  # 16 status bytes
STATUS_READY_BYTE0 = 0x31  # gACT = 1, gIMC = 3, basic mode, gGTO = 0, gSTA = 0

Quad = tuple[int, int, int, int]  # per finger (A, B, C, S)


class FaultCode(IntEnum):
    """gFLT values (FACTS.md). 5-7 are "action delayed" notices; 0xD/0xE are major faults."""

    NONE = 0x00
    ACTIVATION_DELAYED = 0x05  # reactivation must complete before the action runs
    MODE_CHANGE_DELAYED = 0x06  # the mode change must complete before the action runs
    ACTIVATION_BIT_NOT_SET = 0x07  # rACT must be set before any action
    COMM_NOT_READY = 0x09  # the communication chip is not ready (booting)
    AUTOMATIC_RELEASE = 0x0B  # automatic release in progress
    ACTIVATION_FAULT = 0x0D  # activation failed (reset and reactivate)
    MODE_CHANGE_FAULT = 0x0E  # mode change failed (reset and reactivate)
    AUTOMATIC_RELEASE_DONE = 0x0F  # automatic release completed (reset and reactivate)


# Faults after which the gripper does not execute commands until reset + reactivation.
BLOCKING_FAULTS = frozenset(
    {
        FaultCode.ACTIVATION_BIT_NOT_SET,
        FaultCode.COMM_NOT_READY,
        FaultCode.ACTIVATION_FAULT,
        FaultCode.MODE_CHANGE_FAULT,
        FaultCode.AUTOMATIC_RELEASE_DONE,
    }
)


def describe_fault(code: int) -> str:
    """The fault's name, e.g. ``"ACTIVATION_FAULT (0x0D)"``, or ``"unknown (0x..)"``."""
    try:
        return f"{FaultCode(code).name} (0x{code:02X})"
    except ValueError:
        return f"unknown (0x{code:02X})"


def _check_byte(name: str, value: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 255:
        raise UsageError(f"{name} must be an integer byte in 0..255, got {value!r}")
    return value


def _check_quad(name: str, values: Sequence[int]) -> Quad:
    if len(values) != 4:
        raise UsageError(f"{name} needs 4 values (fingers A, B, C, scissor), got {len(values)}")
    a, b, c, s = (_check_byte(f"{name}[{i}]", int(v)) for i, v in enumerate(values))
    return (a, b, c, s)


def bytes_to_registers(data: Sequence[int]) -> list[int]:
    """Pack an even number of bytes into registers, the lower byte index in the high byte."""
    if len(data) % 2:
        raise UsageError(f"need an even number of bytes to fill registers, got {len(data)}")
    vals = [_check_byte(f"byte[{i}]", int(b)) for i, b in enumerate(data)]
    return [(vals[i] << 8) | vals[i + 1] for i in range(0, len(vals), 2)]


def registers_to_bytes(regs: Sequence[int], count: int) -> list[int]:
    """Unpack exactly ``count`` 16-bit registers into 2 * ``count`` bytes."""
    if len(regs) != count:
        raise UsageError(f"expected {count} registers, got {len(regs)}")
    out: list[int] = []
    for i, r in enumerate(regs):
        if isinstance(r, bool) or not isinstance(r, int) or not 0 <= r <= 0xFFFF:
            raise UsageError(f"register[{i}] must be an integer in 0..65535, got {r!r}")
        out += [r >> 8, r & 0xFF]
    return out


@dataclass(frozen=True)
class RobotiqRequest:
    """The request bytes, decoded. Per-finger tuples are (A, B, C, S); with ``individual_fingers``
    False only A's entries count (for all fingers), likewise S with ``individual_scissor``."""

    activate: bool = False  # rACT
    mode: GripperMode = GripperMode.BASIC  # rMOD
    go_to: bool = False  # rGTO
    auto_release: bool = False  # rATR
    glove: bool = False  # rGLV
    individual_fingers: bool = False  # rICF
    individual_scissor: bool = False  # rICS
    position: Quad = (0, 0, 0, 0)  # rPRx, 0 = open ... 255 = closed
    speed: Quad = (0, 0, 0, 0)  # rSPx, 0 ≈ 22 mm/s ... 255 ≈ 110 mm/s
    force: Quad = (0, 0, 0, 0)  # rFRx, 0 ≈ 15 N ... 255 ≈ 60 N

    def __post_init__(self) -> None:
        if not isinstance(self.mode, GripperMode):
            raise UsageError(f"mode must be a GripperMode, got {self.mode!r}")
        for name in ("position", "speed", "force"):
            object.__setattr__(self, name, _check_quad(name, getattr(self, name)))

    @staticmethod
    def command(
        position: int, speed: int, force: int, mode: GripperMode = GripperMode.PINCH
    ) -> RobotiqRequest:
        """An activated go-to request with the same position/speed/force for every finger."""
        return RobotiqRequest(
            activate=True,
            mode=mode,
            go_to=True,
            position=(position,) * 4,  # type: ignore[arg-type]
            speed=(speed,) * 4,  # type: ignore[arg-type]
            force=(force,) * 4,  # type: ignore[arg-type]
        )


def encode_request(req: RobotiqRequest) -> list[int]:
    """`RobotiqRequest` -> the 8 request registers (FC16 from address 0)."""
    b0 = (
        int(req.activate)
        | int(req.mode) << 1
        | int(req.go_to) << 3
        | int(req.auto_release) << 4
    )
    b1 = int(req.glove) | int(req.individual_fingers) << 2 | int(req.individual_scissor) << 3
    data = [b0, b1, 0]
    for k in range(4):
        data += [req.position[k], req.speed[k], req.force[k]]
    return bytes_to_registers([*data, 0])


def decode_request(regs: Sequence[int]) -> RobotiqRequest:
    """The 8 request registers -> `RobotiqRequest`. Reserved bits and bytes are ignored."""
    d = registers_to_bytes(regs, REQUEST_REGISTER_COUNT)
    q = [tuple(d[3 + 3 * k + j] for k in range(4)) for j in range(3)]
    return RobotiqRequest(
        activate=bool(d[0] & 1),
        mode=GripperMode((d[0] >> 1) & 3),
        go_to=bool(d[0] >> 3 & 1),
        auto_release=bool(d[0] >> 4 & 1),
        glove=bool(d[1] & 1),
        individual_fingers=bool(d[1] >> 2 & 1),
        individual_scissor=bool(d[1] >> 3 & 1),
        position=q[0],  # type: ignore[arg-type]
        speed=q[1],  # type: ignore[arg-type]
        force=q[2],  # type: ignore[arg-type]
    )


def encode_status(status: GripperStatus) -> list[int]:
    """`GripperStatus` -> the 8 status (input) registers, as the gripper reports them."""
    two_bit = {"init_status": status.init_status, "motion": int(status.motion)}
    for k, v in enumerate(status.detection):
        two_bit[f"detection[{k}]"] = int(v)
    for name, v in two_bit.items():
        if not 0 <= v <= 3:
            raise UsageError(f"status {name} is a 2-bit field (0..3), got {v!r}")
    if len(status.detection) != 4:
        raise UsageError(f"status detection needs 4 values, got {len(status.detection)}")
    b0 = (
        int(status.activated)
        | int(status.mode) << 1
        | int(status.go_to) << 3
        | status.init_status << 4
        | int(status.motion) << 6
    )
    b1 = sum(int(v) << (2 * k) for k, v in enumerate(status.detection))
    data = [b0, b1, _check_byte("fault", int(status.fault))]
    echo = _check_quad("position_request", status.position_request)
    pos = _check_quad("position", status.position)
    cur = _check_quad("current", status.current)
    for k in range(4):
        data += [echo[k], pos[k], cur[k]]
    return bytes_to_registers([*data, 0])


def decode_status(regs: Sequence[int]) -> GripperStatus:
    """The 8 status (input) registers -> `GripperStatus`."""
    d = registers_to_bytes(regs, STATUS_REGISTER_COUNT)
    per = [tuple(d[3 + 3 * k + j] for k in range(4)) for j in range(3)]
    return GripperStatus(
        activated=bool(d[0] & 1),
        mode=GripperMode((d[0] >> 1) & 3),
        go_to=bool(d[0] >> 3 & 1),
        init_status=(d[0] >> 4) & 3,
        motion=MotionStatus((d[0] >> 6) & 3),
        detection=tuple((d[1] >> (2 * k)) & 3 for k in range(4)),  # type: ignore[arg-type]
        fault=d[2],
        position_request=per[0],  # type: ignore[arg-type]
        position=per[1],  # type: ignore[arg-type]
        current=per[2],  # type: ignore[arg-type]
    )

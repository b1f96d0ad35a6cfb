"""The emulated 3F driven with nothing but the byte sequences of Robotiq's 3-Finger manual
("Modbus TCP example": activate, poll, close at full speed and force, poll), over a raw TCP
socket on a random free loopback address — no pymodbus client, no project codec on the client side.

Manual values checked: the activation request ``... 10 00 00 00 03 06 01 00 00 00 00 00`` is
answered ``... 10 00 00 00 03``; the status register reads 0x1100 while activating and 0x3100
once done; the close ``... 06 09 00 00 FF FF FF`` reads 0x39C0 while moving, 0xF9FF at the
request (nothing between the fingers) and 0xB9EA when all fingers stopped on an object.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator

import pytest
from loopback import free_port, fresh_host

from hardware.drivers.robotiq3f import Robotiq3F, Robotiq3FConfig
from hardware.drivers.robotiq_registers import encode_status
from hardware.emulate.kinematic_gripper import KinematicGripperConfig, KinematicGripperEmulator
from hardware.emulate.modbus_gripper import ModbusGripperServer, manual_status
from twin.robot.interface import GripperMode, GripperStatus, MotionStatus

HOST = fresh_host()
ACTIVATE = bytes.fromhex("339A 0000 000D 02 10 0000 0003 06 0100 0000 0000")
ACTIVATE_ACK = bytes.fromhex("339A 0000 0006 02 10 0000 0003")
READ_ONE = bytes.fromhex("4533 0000 0006 02 04 0000 0001")
CLOSE = bytes.fromhex("71EE 0000 000D 02 10 0000 0003 06 0900 00FF FFFF")
CLOSE_ACK = bytes.fromhex("71EE 0000 0006 02 10 0000 0003")
READ_EIGHT = bytes.fromhex("776B 0000 0006 02 04 0000 0008")
DEADLINE_S = 10.0  # documented bound: activation 0.3 s, a full close < 1 s at speed 255


def _transact(sock: socket.socket, frame: bytes) -> bytes:
    sock.sendall(frame)
    head = b""
    while len(head) < 6:
        head += sock.recv(6 - len(head))
    n = int.from_bytes(head[4:6], "big")
    body = b""
    while len(body) < n:
        body += sock.recv(n - len(body))
    return head + body


def _poll(sock: socket.socket, frame: bytes, done: bytes) -> list[bytes]:
    """Poll until the first status register reads ``done`` (2 bytes); the distinct registers seen."""
    seen: list[bytes] = []
    t_end = time.monotonic() + DEADLINE_S
    while time.monotonic() < t_end:
        reply = _transact(sock, frame)
        reg0 = reply[9:11]
        if not seen or seen[-1] != reg0:
            seen.append(reg0)
        if reg0 == done:
            return seen
        time.sleep(0.005)
    return seen


@pytest.fixture(params=[None, 0.06], ids=["empty", "object"])
def manual_socket(request: pytest.FixtureRequest) -> Iterator[tuple[socket.socket, float | None]]:
    emu = KinematicGripperEmulator(KinematicGripperConfig(activation_s=0.3, object_width_m=request.param))
    server = ModbusGripperServer(emu, host=HOST, port=free_port(HOST)).start()
    sock = socket.create_connection((HOST, server.port), timeout=2.0)
    yield sock, request.param
    sock.close()
    server.stop()


def test_manual_byte_sequences(manual_socket: tuple[socket.socket, float | None]) -> None:
    sock, width = manual_socket
    assert _transact(sock, ACTIVATE) == ACTIVATE_ACK
    seen = _poll(sock, READ_ONE, bytes.fromhex("3100"))
    assert seen == [bytes.fromhex("1100"), bytes.fromhex("3100")]  # exactly as the manual
    reply = _transact(sock, READ_ONE)
    assert reply == bytes.fromhex("4533 0000 0005 02 04 02 3100")
    assert _transact(sock, CLOSE) == CLOSE_ACK
    final = bytes.fromhex("F9FF") if width is None else bytes.fromhex("B9EA")
    seen = _poll(sock, READ_EIGHT, final)
    assert seen[0] == bytes.fromhex("39C0") and seen[-1] == final
    assert set(seen) <= {bytes.fromhex("3100"), bytes.fromhex("39C0"), final}  # nothing else between
    reply = _transact(sock, READ_EIGHT)
    assert reply[:9] == bytes.fromhex("776B 0000 0013 02 04 10")  # 8 registers, the manual's header
    assert reply[11] == 0x00 and reply[12] == 0xFF  # no fault; position request echo 255


def test_driver_still_works_with_manual_bytes(manual_socket: tuple[socket.socket, float | None]) -> None:
    """hardware.drivers.robotiq3f on the corrected emulator: activate, pinch, close, open."""
    sock, width = manual_socket
    port = sock.getpeername()[1]
    with Robotiq3F(Robotiq3FConfig(HOST, port, timeout_s=0.5, poll_hz=100)) as g:
        assert g.activate(timeout_s=DEADLINE_S).ready
        assert g.set_mode("pinch", timeout_s=DEADLINE_S).mode == GripperMode.PINCH
        st = g.move(255, 255, 255, timeout_s=DEADLINE_S)
        assert st.motion == (MotionStatus.AT_REQUEST if width is None else MotionStatus.ALL_STOPPED_EARLY)
        assert st.object_held == (width is not None)
        assert g.move(0, 255, 255, timeout_s=DEADLINE_S).motion == MotionStatus.AT_REQUEST


def test_status_without_go_to_is_masked_for_every_backend() -> None:
    """The twin's SimGripper reported gSTA 3 after activation (0xF1); the device image reads 0x31."""
    twin_like = GripperStatus(activated=True, mode=GripperMode.BASIC, go_to=False, init_status=3,
                              motion=MotionStatus.AT_REQUEST, detection=(3, 3, 3, 3))
    regs = encode_status(manual_status(twin_like))
    assert regs[0] == 0x3100
    activating = GripperStatus(activated=True, mode=GripperMode.BASIC, go_to=False, init_status=1,
                               motion=MotionStatus.AT_REQUEST, detection=(0, 0, 0, 3))
    assert encode_status(manual_status(activating))[0] == 0x1100

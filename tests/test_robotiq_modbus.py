"""Robotiq 3F over Modbus TCP: register codec, the `Robotiq3F` driver (real pymodbus client) and
the `ModbusGripperServer` emulator, all on 127.0.0.1 with a free high port per test."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from loopback import free_port
from polling import until
from pymodbus.client import ModbusTcpClient

from hardware.drivers.robotiq3f import (
    GripperActivationTimeout,
    GripperConnectionError,
    GripperFaultError,
    Robotiq3F,
    Robotiq3FConfig,
)
from hardware.drivers.robotiq_registers import (
    STATUS_READY_BYTE0,
    FaultCode,
    RobotiqRequest,
    bytes_to_registers,
    decode_request,
    decode_status,
    describe_fault,
    encode_request,
    encode_status,
)
from hardware.emulate.kinematic_gripper import KinematicGripperConfig, KinematicGripperEmulator
from hardware.emulate.modbus_gripper import ModbusGripperServer
from twin.errors import UsageError
from twin.robot.interface import (
    Gripper,
    GripperMode,
    GripperStatus,
    MotionRejected,
    MotionStatus,
    ObjectDetection,
)

FAST = KinematicGripperConfig(activation_s=0.2, mode_change_s=0.1)
WIDTH = 0.06  # m, object between the fingers: contact at 255 (1 - 0.06 / 0.155) ≈ 156


@dataclass
class Rig:
    emu: KinematicGripperEmulator
    server: ModbusGripperServer
    gripper: Robotiq3F


@pytest.fixture
def rig() -> Iterator[Rig]:
    emu = KinematicGripperEmulator(FAST)
    server = ModbusGripperServer(emu, port=free_port()).start()
    gripper = Robotiq3F(Robotiq3FConfig("127.0.0.1", server.port, timeout_s=0.5, poll_hz=100))
    gripper.connect()
    yield Rig(emu, server, gripper)
    gripper.close()
    server.stop()


# -- codec -------------------------------------------------------------------------------------
def test_facts_activation_example() -> None:
    assert encode_request(RobotiqRequest(activate=True))[:3] == [0x0100, 0, 0]
    st = decode_status([STATUS_READY_BYTE0 << 8] + [0] * 7)
    assert st.activated and st.init_status == 3 and st.ready
    assert st.mode == GripperMode.BASIC and not st.go_to and st.motion == MotionStatus.MOVING
    assert encode_status(st)[0] >> 8 == 0x31


def test_lower_byte_index_sits_in_high_byte() -> None:
    assert bytes_to_registers([0x12, 0x34, 0xAB, 0xCD]) == [0x1234, 0xABCD]
    req = RobotiqRequest.command(position=0x12, speed=0x34, force=0x56)
    regs = encode_request(req)
    assert regs[0] == (0x01 | 1 << 1 | 1 << 3) << 8  # byte 0 = rACT | rMOD=pinch | rGTO; byte 1 = 0
    assert regs[1] == 0x0012  # byte 2 reserved, byte 3 = position A
    assert regs[2] == 0x3456  # bytes 4, 5 = speed A, force A


def test_request_round_trip_random() -> None:
    rng = np.random.default_rng(7)
    for _ in range(300):
        flags = [bool(b) for b in rng.integers(0, 2, size=6)]
        quads = [tuple(int(v) for v in rng.integers(0, 256, size=4)) for _ in range(3)]
        req = RobotiqRequest(
            flags[0], GripperMode(int(rng.integers(0, 4))), *flags[1:], *quads  # type: ignore[arg-type]
        )
        regs = encode_request(req)
        assert len(regs) == 8 and all(0 <= r <= 0xFFFF for r in regs)
        assert decode_request(regs) == req


def test_status_round_trip_random() -> None:
    rng = np.random.default_rng(11)
    for _ in range(300):
        data = [int(b) for b in rng.integers(0, 256, size=15)] + [0]  # byte 15 reserved
        regs = bytes_to_registers(data)
        st = decode_status(regs)
        assert encode_status(st) == regs
        assert st.fault == data[2] and st.position == (data[4], data[7], data[10], data[13])
        assert st.detection == tuple((data[1] >> 2 * k) & 3 for k in range(4))


def test_codec_refuses_bad_input() -> None:
    with pytest.raises(UsageError, match="expected 8 registers"):
        decode_status([0] * 7)
    with pytest.raises(UsageError, match=r"0\.\.65535"):
        decode_request([0x10000] + [0] * 7)
    with pytest.raises(UsageError, match=r"0\.\.255"):
        RobotiqRequest(position=(256, 0, 0, 0))
    with pytest.raises(UsageError, match="4 values"):
        RobotiqRequest(speed=(1, 2, 3))  # type: ignore[arg-type]
    bad = GripperStatus(True, GripperMode.BASIC, False, 5, MotionStatus.MOVING, (0, 0, 0, 0))
    with pytest.raises(UsageError, match="2-bit"):
        encode_status(bad)
    assert FaultCode(0x0D) == FaultCode.ACTIVATION_FAULT
    assert describe_fault(0x0E) == "MODE_CHANGE_FAULT (0x0E)"
    assert "unknown" in describe_fault(0x42)


# -- through the server -------------------------------------------------------------------------
def test_raw_registers_through_server(rig: Rig) -> None:
    """A plain pymodbus client speaks the documented protocol: FC16 [0x0100, 0, 0] to unit 2,
    then FC04 until status byte 0 reads 0x31."""
    client = ModbusTcpClient("127.0.0.1", port=rig.server.port, timeout=0.5, retries=0)
    assert client.connect()
    try:
        rig.gripper.activate()  # the driver's reset + activate leaves the gripper ready
        rig.server.writes_received = 0
        assert not client.write_registers(0, [0, 0, 0], device_id=2).isError()  # reset
        deadline = time.monotonic() + 1.0
        while client.read_input_registers(0, count=8, device_id=2).registers[0] >> 8 != 0:
            assert time.monotonic() < deadline, "gACT never cleared after the reset"
            time.sleep(0.005)
        assert not client.write_registers(0, [0x0100, 0, 0], device_id=2).isError()
        assert rig.server.writes_received == 2 and rig.server.request.activate
        seen: list[int] = []
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            rr = client.read_input_registers(0, count=8, device_id=2)
            seen.append(rr.registers[0] >> 8)
            if seen[-1] == 0x31:
                break
            time.sleep(0.01)
        assert seen[-1] == 0x31
        assert 0x11 in seen  # gACT = 1, gIMC = 1: activation in progress was visible
        echo = client.read_holding_registers(0, count=3, device_id=2).registers
        assert echo == [0x0100, 0, 0]
    finally:
        client.close()


def test_activate_pinch_close_flow(rig: Rig) -> None:
    g = rig.gripper
    rig.emu.set_object_width(WIDTH)
    st = g.activate(timeout_s=2.0)
    assert st.ready and st.fault == 0
    st = g.set_mode("pinch", timeout_s=2.0)
    assert st.mode == GripperMode.PINCH and st.init_status == 3
    t0 = time.monotonic()
    st = g.move(255, speed=255, force=120, timeout_s=3.0)
    took = time.monotonic() - t0
    assert st.position_request[:3] == (255, 255, 255)
    assert st.detection[:3] == (ObjectDetection.CONTACT_CLOSING,) * 3
    assert st.motion == MotionStatus.ALL_STOPPED_EARLY and st.object_held
    assert all(150 <= p <= 160 for p in st.position[:3])  # stopped at the object, not at 255
    assert st.current[:3] == (120, 120, 120)
    # 156 position units at 110 mm/s over a 77.5 mm stroke: ≈ 0.43 s
    assert 0.3 < took < 1.0
    st = g.move(0, wait=True, timeout_s=3.0)
    assert st.motion == MotionStatus.AT_REQUEST and st.position[:3] == (0, 0, 0)
    assert not st.object_held
    rig.emu.set_object_width(None)
    st = g.move(255, timeout_s=3.0)
    assert st.motion == MotionStatus.AT_REQUEST and st.position[:3] == (255, 255, 255)
    assert rig.server.backend_errors == []


def test_invalid_commands_send_nothing(rig: Rig) -> None:
    g = rig.gripper
    g.activate()
    before = rig.server.writes_received
    bad: list[dict[str, Any]] = [
        {"position": 256},
        {"position": -1},
        {"position": 1.5},
        {"position": 10, "speed": 300},
        {"position": 10, "force": -5},
        {"position": 10, "timeout_s": -1.0},
        {"position": 10, "timeout_s": float("nan")},
    ]
    for kwargs in bad:
        with pytest.raises(MotionRejected):
            g.move(**kwargs)
    with pytest.raises(MotionRejected, match="allowed: basic, pinch, wide, scissor"):
        g.set_mode("claw")
    time.sleep(0.05)
    assert rig.server.writes_received == before
    with pytest.raises(UsageError):
        Robotiq3FConfig("127.0.0.1", port=70000)
    with pytest.raises(UsageError):
        Robotiq3FConfig("127.0.0.1", timeout_s=0.0)


def test_move_before_activation_is_a_fault(rig: Rig) -> None:
    with pytest.raises(GripperFaultError) as err:
        rig.gripper.move(200, timeout_s=1.0)
    assert err.value.code == FaultCode.ACTIVATION_BIT_NOT_SET
    assert rig.gripper.status().position[:3] == (0, 0, 0)  # nothing moved


def test_injected_fault_is_reported_and_cleared_by_reactivation(rig: Rig) -> None:
    g = rig.gripper
    g.activate()
    rig.server.inject_fault(FaultCode.MODE_CHANGE_FAULT)
    assert until(lambda: g.status().fault == FaultCode.MODE_CHANGE_FAULT)  # next 100 Hz status update
    t0 = time.monotonic()
    with pytest.raises(GripperFaultError, match="MODE_CHANGE_FAULT") as err:
        g.move(255, timeout_s=2.0)
    assert err.value.code == 0x0E and time.monotonic() - t0 < 0.5
    st = g.activate(timeout_s=2.0)  # reset + reactivate clears it, as on the device
    assert st.ready and st.fault == 0


def test_dropped_connection_raises_within_timeout(rig: Rig) -> None:
    g = rig.gripper
    g.activate()
    timer = threading.Timer(0.2, rig.server.drop_connections)
    timer.start()
    t0 = time.monotonic()
    with pytest.raises(GripperConnectionError):
        g.move(255, speed=0, wait=True, timeout_s=3.0)  # a slow close: ≈ 3.5 s end to end
    took = time.monotonic() - t0
    timer.join()
    assert 0.15 < took < 0.2 + g.config.timeout_s + 0.2
    assert g.status().activated  # the driver reconnects on the next call


def test_offline_gripper_refuses_within_timeout(rig: Rig) -> None:
    rig.gripper.activate()
    rig.server.set_offline(True)
    t0 = time.monotonic()
    with pytest.raises(GripperConnectionError):
        rig.gripper.status()
    late = Robotiq3F(Robotiq3FConfig("127.0.0.1", rig.server.port, timeout_s=0.5))
    with pytest.raises(GripperConnectionError, match="cannot connect"):
        late.connect()
    assert time.monotonic() - t0 < 1.2
    rig.server.set_offline(False)
    assert late.connect().ready


def test_stalled_activation_times_out(rig: Rig) -> None:
    rig.server.stall_activation()
    t0 = time.monotonic()
    with pytest.raises(GripperActivationTimeout, match="gIMC=1"):
        rig.gripper.activate(timeout_s=0.5)
    assert 0.45 < time.monotonic() - t0 < 0.5 + rig.gripper.config.timeout_s
    st = rig.gripper.status()
    assert st.activated and st.init_status == 1 and not st.ready
    rig.server.stall_activation(False)
    assert rig.gripper.activate(timeout_s=2.0).ready  # a fresh reset + activate succeeds


def test_unreachable_port_and_taken_port() -> None:
    port = free_port()
    t0 = time.monotonic()
    with pytest.raises(GripperConnectionError):
        Robotiq3F(Robotiq3FConfig("127.0.0.1", port, timeout_s=0.5)).connect()
    assert time.monotonic() - t0 < 1.0
    with ModbusGripperServer(KinematicGripperEmulator(FAST), port=port), pytest.raises(
        UsageError, match="cannot serve"
    ):
        ModbusGripperServer(KinematicGripperEmulator(FAST), port=port).start()


class LockAudit:
    """Wraps a backend and records, for each call, whether the server held the shared lock."""

    def __init__(self, inner: Gripper, lock: threading.Lock) -> None:
        self.inner, self.lock = inner, lock
        self.held: list[bool] = []

    def __getattr__(self, name: str) -> Any:
        fn = getattr(self.inner, name)

        def call(*args: Any, **kwargs: Any) -> Any:
            self.held.append(self.lock.locked())
            return fn(*args, **kwargs)

        return call


def test_backend_only_touched_under_the_shared_lock() -> None:
    lock = threading.Lock()
    audit = LockAudit(KinematicGripperEmulator(FAST), lock)
    with ModbusGripperServer(audit, port=free_port(), lock=lock) as server:  # type: ignore[arg-type]
        g = Robotiq3F(Robotiq3FConfig("127.0.0.1", server.port, timeout_s=0.5))
        g.connect()
        g.activate()
        g.move(100, timeout_s=2.0)
        with lock:  # the physics thread holds the lock: reads keep answering (stale image)
            t0 = time.monotonic()
            assert g.status().position[0] == 100
            assert time.monotonic() - t0 < 0.3
        g.close()
    assert len(audit.held) > 10 and all(audit.held)


def test_second_driver_does_not_reset_an_active_gripper(rig: Rig) -> None:
    """A new session (no explicit connect) seeds its request image from the status: activating
    an already active gripper sends nothing, and the held object stays held."""
    rig.emu.set_object_width(WIDTH)
    rig.gripper.activate()
    assert rig.gripper.move(255, timeout_s=3.0).object_held
    before = rig.server.writes_received
    other = Robotiq3F(Robotiq3FConfig("127.0.0.1", rig.server.port, timeout_s=0.5))
    assert isinstance(other, Gripper) and isinstance(rig.emu, Gripper)
    st = other.activate()
    assert st.ready and st.object_held and rig.server.writes_received == before
    st = other.move(0, timeout_s=3.0)  # its first write keeps rACT = 1
    assert st.activated and st.motion == MotionStatus.AT_REQUEST
    other.close()


def mj_steps(model: Any, data: Any, n: int) -> None:
    import mujoco

    for _ in range(n):
        mujoco.mj_step(model, data)


SCENE = Path(__file__).resolve().parents[1] / "assets" / "robotiq_3f" / "scene.xml"


def test_sim_gripper_backend() -> None:
    """The twin's SimGripper (MuJoCo, gripper on a fixed mount) behind the Modbus server, physics
    stepped at about real time in a background thread under the shared lock."""
    import mujoco

    from twin.robot import sim_gripper as sim

    model = mujoco.MjModel.from_xml_path(str(SCENE))
    data = mujoco.MjData(model)
    lock = threading.Lock()
    backend = sim.SimGripper(model, data, "robotiq_3f/", lambda n: mj_steps(model, data, n))
    stop = threading.Event()

    def physics() -> None:
        t_wall0, t_sim0 = time.monotonic(), data.time
        while not stop.is_set():
            with lock:
                for _ in range(5):
                    mujoco.mj_step(model, data)
                    backend.update(data.time)
            ahead = (data.time - t_sim0) - (time.monotonic() - t_wall0)
            if ahead > 0:
                time.sleep(ahead)

    thread = threading.Thread(target=physics, daemon=True)
    thread.start()
    try:
        with ModbusGripperServer(backend, port=free_port(), lock=lock) as server:
            g = Robotiq3F(Robotiq3FConfig("127.0.0.1", server.port, timeout_s=1.0))
            assert g.activate(timeout_s=10.0).ready
            assert g.set_mode("pinch", timeout_s=10.0).mode == GripperMode.PINCH
            closed = g.move(255, speed=255, force=100, timeout_s=10.0)
            assert closed.motion != MotionStatus.MOVING and closed.position[0] > 150
            opened = g.move(0, timeout_s=10.0)
            assert opened.position[0] < closed.position[0] - 100
            assert server.backend_errors == []
            g.close()
    finally:
        stop.set()
        thread.join(timeout=5.0)

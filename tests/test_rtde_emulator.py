"""The UR controller emulator against the unmodified ur_rtde clients (and a raw RTDE socket).

The emulator runs in a child process (`EmulatorProcess`): ur_rtde's bindings keep the GIL
while they block, so client and Python emulator cannot share a process. ur_rtde has fixed
ports, so each test module draws its own free loopback address (`tests/loopback.py`).
"""

from __future__ import annotations

import socket
import struct
import threading
import time

import numpy as np
import pytest
from loopback import fresh_host
from polling import until
from requires import require

from hardware.emulate.dashboard import DashboardServer
from hardware.emulate.kinematic_arm import KinematicArmEmulator
from hardware.emulate.rtde_server import output_type
from hardware.emulate.script_server import _program_end, parse_control_script
from hardware.emulate.ur_controller import ControllerConfig, EmulatorProcess, URControllerEmulator
from twin.geometry.transforms import pose_to_T

rtde_control = require("rtde_control")
rtde_receive = require("rtde_receive")
dashboard_client = require("dashboard_client")

HOST = fresh_host()


@pytest.fixture(scope="module")
def emu():
    with EmulatorProcess(ControllerConfig(host=HOST)) as process:
        yield process


@pytest.fixture(scope="module")
def clients(emu):
    c = rtde_control.RTDEControlInterface(HOST)
    r = rtde_receive.RTDEReceiveInterface(HOST)
    yield c, r
    c.stopScript()
    c.disconnect()
    r.disconnect()


def test_clients_connect_and_report_modes(emu, clients):
    c, r = clients
    assert c.isProgramRunning()
    assert r.getRobotMode() == 7
    assert r.getSafetyMode() == 1
    assert not r.isProtectiveStopped()
    assert len(r.getActualQ()) == 6
    info = emu.info()
    assert "PolyscopeVersion" in info["dashboard_requests"]
    assert info["programs_received"] >= 1


def test_movej_lands_on_target(clients):
    c, r = clients
    q0 = np.array(r.getActualQ())
    target = q0 + np.array([0.25, -0.1, 0.15, 0.0, 0.1, -0.2])
    assert c.moveJ(target.tolist(), 2.0, 6.0)
    # the receive stream is a separate connection: it shows the end of the motion a few cycles late
    assert until(lambda: np.allclose(r.getActualQ(), target, atol=1e-6) and np.allclose(r.getActualQd(), 0.0))


def test_movel_lands_on_target_on_a_straight_line(clients):
    c, r = clients
    start = np.array(r.getActualTCPPose())
    target = start.copy()
    target[:3] += [0.04, -0.03, -0.05]
    assert c.moveL(target.tolist(), 0.3, 3.0, True)  # async: sample the line meanwhile
    samples = []
    while c.getAsyncOperationProgressEx().isAsyncOperationRunning():
        samples.append(np.array(r.getActualTCPPose()[:3]))
        time.sleep(0.005)
    assert until(lambda: np.allclose(r.getActualTCPPose()[:3], target[:3], atol=1e-5))
    final = np.array(r.getActualTCPPose())
    np.testing.assert_allclose(final[:3], target[:3], atol=1e-5)
    np.testing.assert_allclose(pose_to_T(final)[:3, :3], pose_to_T(target)[:3, :3], atol=1e-5)
    d = (target[:3] - start[:3]) / np.linalg.norm(target[:3] - start[:3])
    off_line = [np.linalg.norm((p - start[:3]) - ((p - start[:3]) @ d) * d) for p in samples]
    assert len(samples) > 10 and max(off_line) < 1e-4


@pytest.mark.parametrize("kind", ["stopL", "stopJ"])
def test_stop_halts_an_async_move_short_of_target(clients, kind):
    c, r = clients
    q0 = np.array(r.getActualQ())
    if kind == "stopL":
        goal = np.array(r.getActualTCPPose())
        goal[1] += 0.3
        assert c.moveL(goal.tolist(), 0.1, 1.0, True)
    else:
        goal = q0.copy()
        goal[0] += 1.0
        assert c.moveJ(goal.tolist(), 0.5, 2.0, True)
    time.sleep(0.3)
    getattr(c, kind)(5.0)
    assert until(lambda: np.allclose(r.getActualQd(), 0.0))  # halted (seen on the receive stream)
    moved_q = np.array(r.getActualQ())
    assert np.max(np.abs(moved_q - q0)) > 0.01  # it did move ...
    if kind == "stopL":
        assert abs(r.getActualTCPPose()[1] - goal[1]) > 0.1  # ... and stopped early
    else:
        assert abs(moved_q[0] - goal[0]) > 0.3
    assert np.allclose(r.getActualQd(), 0.0)
    assert not c.getAsyncOperationProgressEx().isAsyncOperationRunning()
    assert c.isProgramRunning()


def test_raw_rtde_refuses_unknown_and_in_use_variables(emu, clients):
    with socket.create_connection((HOST, 30004), timeout=2.0) as s:
        def request(ptype: str, payload: bytes) -> bytes:
            s.sendall(struct.pack(">HB", 3 + len(payload), ord(ptype)) + payload)
            size, _ = struct.unpack(">HB", s.recv(3))
            return s.recv(size - 3)

        assert request("V", struct.pack(">H", 2)) == b"\x01"
        assert struct.unpack(">IIII", request("v", b""))[0] == 5
        reply = request("O", struct.pack(">d", 125.0) + b"actual_q,no_such_variable")
        assert reply[0] == 0 and reply[1:] == b"VECTOR6D,NOT_FOUND"
        reply = request("I", b"input_int_register_0")  # owned by the control client
        assert reply[0] == 0 and reply[1:] == b"IN_USE"
        reply = request("O", struct.pack(">d", 125.0) + b"timestamp,robot_mode")
        assert reply[0] == 1 and reply[1:] == b"DOUBLE,INT32"


def test_protective_stop_fails_the_motion_then_recovers(emu, clients):
    c, r = clients
    q0 = np.array(r.getActualQ())
    goal = q0.copy()
    goal[0] -= 1.0
    emu.protective_stop(delay_s=0.2)
    t0 = time.perf_counter()
    assert not c.moveJ(goal.tolist(), 0.5, 2.0)
    assert time.perf_counter() - t0 < 3.0  # bounded (generous: CI shares two cores)
    # moveJ returns when the control script stops; the receive stream shows the stop a few
    # cycles later on a busy machine
    assert until(lambda: r.isProtectiveStopped() and r.getSafetyMode() == 3)
    assert not c.isProgramRunning()
    dash = dashboard_client.DashboardClient(HOST)
    dash.connect()
    assert "PROTECTIVE_STOP" in dash.safetystatus()
    dash.unlockProtectiveStop()
    assert "NORMAL" in dash.safetystatus()
    dash.disconnect()
    c.reuploadScript()
    assert until(lambda: c.isProgramRunning() and r.getSafetyMode() == 1)
    assert c.moveJ(q0.tolist(), 2.0, 6.0)


# pieces, without ur_rtde ------------------------------------------------------------------
def test_control_script_recognition_and_register_offsets():
    body = "def rtde_control():\n    global reg_offset_float = # float register offset\n24" \
           "    global reg_offset_int = # int register offset\n24\n# NODE_CONTROL_LOOP_BEGINS\n" \
           "    textmsg(1)\nend\n"
    assert _program_end(body + "def other():") == len(body)
    assert parse_control_script(body) == (24, 24)
    assert parse_control_script("def foo():\n  movej([0,0,0,0,0,0])\nend\n") is None
    assert output_type("output_int_register_47") == "INT32"
    assert output_type("output_int_register_48") == "NOT_FOUND"


def test_dashboard_replies_in_process():
    emu = URControllerEmulator(KinematicArmEmulator(), threading.RLock(),
                               ControllerConfig(host=HOST))
    dash = DashboardServer(emu, HOST, 0)
    assert dash.reply("robotmode") == "Robotmode: RUNNING"
    assert dash.reply("running") == "Program running: false"
    emu.protective_stop()
    assert dash.reply("safetystatus") == "Safetystatus: PROTECTIVE_STOP"
    assert dash.reply("unlock protective stop") == "Protective stop releasing"
    assert dash.reply("safetymode") == "Safetymode: NORMAL"
    assert dash.reply("frobnicate").startswith("could not understand")

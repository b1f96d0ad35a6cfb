"""The twin as hardware: a full removal episode through URArm + Robotiq3F (real ur_rtde and
pymodbus clients) against the twin served over RTDE/dashboard/script/Modbus, compared with the
in-process twin of the same seed; Modbus register round trips through the twin-backed server.

Tolerance of the comparison (stated in the README, section Hardware): the same object, outcome and count of
moved objects on the first pick; disturbance within 3 mm (the emulated cell's physics keeps
running between commands, and gripper polling shifts timings by a few ms).
"""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest
from loopback import free_port, fresh_host
from pymodbus.client import ModbusTcpClient
from requires import require

from hardware.drivers.robotiq3f import Robotiq3F, Robotiq3FConfig
from hardware.drivers.robotiq_registers import decode_status
from hardware.emulate.twin_server import TwinServerConfig, TwinServerProcess
from hardware.emulate.twin_state import TwinStateClient
from twin.cli import main

require("rtde_control")

HOST = fresh_host()
SCENARIO, SEED = "pyramid", 0
FACTOR = 2.5  # sim seconds per wall second in the emulator


MODBUS = free_port(HOST)
STATE = free_port(HOST)


@pytest.fixture(scope="module")
def server():
    cfg = TwinServerConfig(SCENARIO, SEED, host=HOST, modbus_port=MODBUS, state_port=STATE, realtime_factor=FACTOR)
    with TwinServerProcess(cfg) as proc:
        yield proc


def _run(tmp_path, *extra: str) -> tuple[int, dict]:
    out = tmp_path / "out.json"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["run", "--robot", HOST, "--gripper", HOST, "--gripper-port", str(MODBUS), "--state-port",
                     str(STATE), "--camera", "twin", "--policy", "geometric", "--json", *extra])
    text = buf.getvalue()
    out.write_text(text)
    return code, (json.loads(text) if code == 0 else {})


def test_episode_through_the_hardware_drivers_matches_the_in_process_twin(server, tmp_path):
    from policies.registry import make_policy
    from twin.rl.env import RemovalEnv
    from twin.rl.episode import run_episode
    from twin.viz import read_recording

    rrd, csv = tmp_path / "ep.rrd", tmp_path / "ep_rtde.csv"
    code, hw = _run(tmp_path, "--max-steps", "1", "--rrd", str(rrd), "--rtde-log", str(csv))
    assert code == 0
    env = RemovalEnv(mode="physical", source="truth")
    ref = run_episode(env, make_policy("geometric", None, env), "geometric", SCENARIO, SEED, max_steps=1)
    a, b = hw["steps"][0], ref.steps[0]
    assert (a["slot"], a["object"]) == (b.slot, b.object)
    assert a["outcome"]["outcome"] == b.outcome["outcome"] == "success"
    assert a["outcome"]["moved"] == b.outcome["moved"]
    assert a["outcome"]["disturbance_m"] == pytest.approx(b.outcome["disturbance_m"], abs=0.003)
    assert hw["removals"] == ref.removals and hw["target"] == ref.target
    # the emulated cell took the object out: the world state agrees
    with TwinStateClient(HOST, STATE) as client:
        assert a["object"] in client.info()["removed"]
    t = hw["tracking"]
    assert t["motions"] >= 5 and t["outcome_disagreements"] == 0
    assert t["gripper_disagreements"] == []
    # Tracking precision is a benchmark's number (`python benchmarks/bench_hardware.py`: ~0.001 rad
    # on a quiet machine). Here the emulator runs at FACTOR x real time; when the machine cannot
    # hold that pace the measured motion lags the prediction timed at FACTOR x, and the RMS grew to
    # 0.056 rad (a fresh-clone CI run) and 0.097 rad (a loaded run). The bound catches what would be
    # a bug at any load: a wrong joint order, sign or unit (errors of ~1 rad).
    assert t["joint_rms_rad"] is not None and t["joint_rms_rad"] < 0.15, t
    contents = read_recording(rrd)
    paths = contents.entities
    assert any(p.startswith("/real/") for p in paths) and any(p.startswith("/twin/") for p in paths)
    assert any("tracking/tcp_error_mm" in p for p in paths)
    # the recording carries the controller's own stream: `clutternav replay RUN.rrd` fits the same
    # servo model from it as from ur_rtde's CSV of the same run
    replays = []
    for log in (rrd, csv):
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            assert main(["replay", str(log), "--json"]) == 0
        replays.append(json.loads(buf.getvalue()))
    a, b = replays
    assert a["samples"] == b["samples"] > 100
    assert a["fitted"]["latency_s"] == pytest.approx(b["fitted"]["latency_s"], abs=1e-6)  # .rrd times are int64 ns
    assert a["fitted"]["bandwidth_hz"] == pytest.approx(b["fitted"]["bandwidth_hz"], rel=1e-4)
    assert a["after"]["rms_rad"] == pytest.approx(b["after"]["rms_rad"], rel=1e-4)
    # ... and the 3F's status polls travel in the .rrd too (the CSV has none); this server runs
    # faster than real time, so a move spans only a few 50 Hz polls and the finger-rate fit says
    # so instead of guessing (the fit itself: tests/test_gripper_speed.py)
    assert "gripper" not in b and "gripper" in a
    assert "rate_255_counts_s" in a["gripper"] or "no free finger motion" in a["gripper"]["error"]


def test_modbus_register_round_trips_through_the_twin_gripper(server):
    with Robotiq3F(Robotiq3FConfig(HOST, MODBUS)) as g:
        st = g.activate()
        assert st.ready and st.mode.name == "PINCH"
        st = g.move(120, 255, 50, wait=True, timeout_s=5.0)
        assert st.position_request[0] == 120 and abs(st.position[0] - 120) <= 6
        raw = ModbusTcpClient(HOST, port=MODBUS)
        assert raw.connect()
        regs = raw.read_input_registers(0, count=8, device_id=2).registers
        decoded = decode_status(regs)
        assert decoded.position_request[0] == 120 and decoded.ready
        assert regs[0] >> 8 == decoded.activated | decoded.mode << 1 | decoded.go_to << 3 | 3 << 4 | decoded.motion << 6
        raw.close()
        st = g.move(0, 255, 50, wait=True)
        assert st.position[0] <= 6
    info = server.info()
    assert info["gripper_writes"] >= 2 and info["gripper_fault"] == 0


def test_rtde_stream_shows_the_motion_in_real_time(server):
    import time

    from hardware.drivers.ur_arm import URArm, URArmConfig

    with URArm(URArmConfig(host=HOST, tcp_offset=(0, 0, 0.2185, 0, 0, 0), position_tol=0.005)) as arm:
        p0 = arm.actual_tcp_pose()
        goal = p0.copy()
        goal[2] += 0.10
        t0 = time.perf_counter()
        res = arm.move_l(goal, 0.1, 1.0)
        wall = time.perf_counter() - t0
        assert res.ok
        # ~1.1 s of robot time at FACTOR x real time: not instant (the stream is paced to the clock);
        # the wall time also holds URArm's planning on the twin's model, seconds on a busy machine,
        # so "not stalled" gets a generous ceiling (a stalled motion ends at URArm's own timeout)
        assert 0.5 * 1.1 / FACTOR < wall < 1.1 / FACTOR + 10.0
        np.testing.assert_allclose(arm.actual_tcp_pose()[:3], goal[:3], atol=0.005)
        assert arm.move_l(p0, 0.25, 1.2).ok


def test_dry_run_plans_and_logs_without_sending(server, tmp_path):
    before = server.info()
    rrd = tmp_path / "dry.rrd"
    code = main(["run", "--robot", HOST, "--gripper", HOST, "--gripper-port", str(MODBUS), "--camera", "twin",
                 "--dry-run", "--scenario", SCENARIO, "--policy", "geometric", "--max-steps", "1", "--rrd", str(rrd)])
    after = server.info()
    assert code == 0 and rrd.is_file()
    assert after["gripper_writes"] == before["gripper_writes"]  # nothing reached the gripper
    assert after["commands"] == before["commands"]  # no control script uploaded, no command sent

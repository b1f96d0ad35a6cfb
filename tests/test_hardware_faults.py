"""Bad input and injected faults on the hardware path: each ends `clutternav run` with exit code 2
and a one-line message within a bounded time, nothing commanded after it, the recording closed.

The emulated cell is the twin (`TwinServerProcess`) on a random free loopback address
(`loopback.fresh_host`); clients are the real ur_rtde
and pymodbus ones.
"""

from __future__ import annotations

import time

import pytest
from loopback import free_port, fresh_host, silent_host
from requires import require

from hardware.emulate.twin_server import TwinServerConfig, TwinServerProcess
from twin.cli import main

require("rtde_control")

HOST = fresh_host()
SILENT = silent_host()  # nothing listens there: an unreachable robot
FACTOR = 3.0
MOVES = {1, 2, 3, 4}  # ur_rtde command ids of moveJ / moveL


MODBUS, STATE = free_port(HOST), free_port(HOST)


@pytest.fixture(scope="module")
def server():
    cfg = TwinServerConfig("pyramid", 0, host=HOST, modbus_port=MODBUS, state_port=STATE, realtime_factor=FACTOR)
    with TwinServerProcess(cfg) as proc:
        yield proc


def run(capsys, *args: str, host: str = HOST, modbus: int | None = None, state: int | None = None
        ) -> tuple[int, str, float]:
    t0 = time.perf_counter()
    code = main(["run", "--robot", host, "--gripper", host, "--gripper-port", str(modbus or MODBUS),
                 "--state-port", str(state or STATE), "--camera", "twin", "--policy", "geometric",
                 "--timeout", "1.0", *args])
    err = capsys.readouterr().err.strip()
    return code, err, time.perf_counter() - t0


def test_unreachable_robot_fails_fast(capsys):
    run(capsys, host=SILENT)  # the first call pays the imports; the bound is on the network wait
    code, err, dt = run(capsys, host=SILENT)
    assert code == 2 and "unreachable" in err and len(err.splitlines()) == 1
    assert dt < 5.0


def test_wrong_gripper_port_fails_fast(server, capsys):
    code, err, dt = run(capsys, modbus=free_port(HOST))
    assert code == 2 and "gripper" in err and "cannot connect" in err
    assert dt < 8.0


def test_protocol_version_mismatch_is_reported():
    host = fresh_host()
    cfg = TwinServerConfig("stack", 0, 2, host=host, modbus_port=free_port(host), state_port=free_port(host),
                           rtde_versions=(1,))
    with TwinServerProcess(cfg) as proc:
        code = main(["run", "--robot", host, "--gripper", host, "--gripper-port", str(cfg.modbus_port),
                     "--state-port", str(cfg.state_port), "--camera", "twin", "--policy", "random"])
        assert code == 2
        assert proc.info()["gripper_writes"] == 0  # nothing reached the gripper either


def test_bad_calibration_file_is_refused_before_connecting(tmp_path, capsys):
    bad = tmp_path / "cal.json"
    bad.write_text('{"format": "clutternav-camera-calibration/1", "T_base_cam": '
                   '[[2,0,0,0],[0,1,0,0],[0,0,1,1],[0,0,0,1]]}')
    t0 = time.perf_counter()
    code = main(["run", "--robot", SILENT, "--gripper", SILENT, "--camera", "realsense",
                 "--calibration", str(bad), "--policy", "random"])
    err = capsys.readouterr().err
    assert code == 2 and "not orthonormal" in err and time.perf_counter() - t0 < 10


def test_command_outside_the_envelope_sends_nothing(server, capsys, tmp_path):
    rrd = tmp_path / "env.rrd"
    code, err, _ = run(capsys, "--max-tcp-speed", "0.05", "--rrd", str(rrd))
    assert code == 2 and "TCP speed cap" in err
    assert rrd.is_file() and not rrd.with_name("env.rrd.tmp").exists()
    commands = server.info()["commands"]  # of the control script this run uploaded
    assert commands and not MOVES & set(commands)  # set_tcp, set_payload, stop: no motion went out


def test_gripper_that_never_activates_times_out(server, capsys):
    from pymodbus.client import ModbusTcpClient

    raw = ModbusTcpClient(HOST, port=MODBUS)
    assert raw.connect()
    raw.write_registers(0, [0, 0, 0], device_id=2)  # rACT = 0: the gripper is reset
    raw.close()
    server.call("stall_gripper_activation", True)
    try:
        code, err, dt = run(capsys, "--max-steps", "1")
    finally:
        server.call("stall_gripper_activation", False)
    assert code == 2 and "did not finish activating" in err
    assert dt < 12.0


def test_gripper_fault_during_the_episode_stops_it(server, capsys, tmp_path):
    server.call("at_motion", 2, "gripper_fault", 0x0D)  # mid-episode however slow the machine is
    code, err, _ = run(capsys, "--max-steps", "1", "--rrd", str(tmp_path / "f.rrd"))
    assert code == 2 and "ACTIVATION_FAULT" in err
    assert (tmp_path / "f.rrd").is_file()


def test_protective_stop_during_a_motion_stops_the_episode(server, capsys, tmp_path):
    server.call("at_motion", 2, "protective_stop")  # as the episode's second motion starts
    code, err, _ = run(capsys, "--max-steps", "1", "--rrd", str(tmp_path / "p.rrd"), "--dataset", str(tmp_path / "ds"))
    info = server.info()
    server.call("unlock_protective_stop")
    assert code == 2 and "protective stop" in err
    assert info["safety_mode"] == 3
    assert (tmp_path / "p.rrd").is_file()
    # the episode up to the fault is a dataset (no staging folder left): its record says it faulted
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds", "p.rrd"] and "the episode up to the fault" in err
    from twin.dataset.reader import open_dataset, read_episodes

    (ep,) = read_episodes(open_dataset(tmp_path / "ds"))
    assert ep.meta["record"]["end"] == "fault" and "protective stop" in ep.meta["record"]["fault"]
    assert ep.meta["source"] == "emulated" and len(ep.frames) >= 1 and not ep.meta["record"]["success"]


def test_lost_object_during_the_lift_is_reported_as_dropped(server, capsys):
    server.call("lose_object_at_next_lift")
    code = main(["run", "--robot", HOST, "--gripper", HOST, "--gripper-port", str(MODBUS), "--state-port",
                 str(STATE), "--camera", "twin", "--policy", "geometric", "--max-steps", "1", "--json"])
    captured = capsys.readouterr()
    import json

    assert code == 0, f"clutternav run failed: {captured.err.strip()}"
    res = json.loads(captured.out)
    assert res["steps"][0]["outcome"]["outcome"] == "dropped"
    assert server.info()["lost"] == [res["steps"][0]["object"]]


@pytest.mark.slow
def test_dropped_connection_stops_the_episode(server, capsys):
    server.call("drop_connection", 3.0, delay_s=2.0)
    code, err, dt = run(capsys, "--max-steps", "1")
    assert code == 2 and ("connection" in err.lower() or "lost" in err)
    assert dt < 30.0
    time.sleep(3.0)  # the controller refuses connections for 3 s

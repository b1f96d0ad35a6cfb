"""Replay and identification (`hardware.episode.identify`): the UR emulator with injected command latency
and per-joint servo bandwidth (`hardware.emulate.kinematic_arm.ServoParams`) is driven through
the real ur_rtde clients while ur_rtde's own file recording logs it; the fit recovers the
injected parameters within 10 % and the replay error after the fit is below the one before.
Served on a random free loopback address."""

from __future__ import annotations

import contextlib
import functools
import io
import json

import numpy as np
import pytest
from loopback import fresh_host
from requires import require

from hardware.drivers.ur_arm import URArm, URArmConfig
from hardware.emulate.kinematic_arm import KinematicArmEmulator
from hardware.emulate.ur_controller import ControllerConfig, EmulatorProcess
from hardware.episode.identify import JointLog, fit, read_rtde_csv, simulate, tracking_rms
from twin.cli import main
from twin.robot.servo import ServoParams
from twin.robot.ur_kinematics import HOME_Q

require("rtde_control")

HOST = fresh_host()
TRUE = ServoParams(0.05, (2.0, 2.5, 3.0, 4.0, 5.0, 6.0))
SWING = np.array([0.3, -0.2, 0.25, 0.3, -0.35, 0.4])  # rad, every joint moves


def record(path: str, params: ServoParams) -> None:
    import rtde_receive

    factory = functools.partial(KinematicArmEmulator, servo=params)
    with EmulatorProcess(ControllerConfig(host=HOST), arm_factory=factory), \
            URArm(URArmConfig(host=HOST, joint_tol=1e-3)) as arm:
        rec = rtde_receive.RTDEReceiveInterface(HOST, 500.0, ["timestamp", "target_q", "actual_q"])
        assert rec.startFileRecording(path, ["timestamp", "target_q", "actual_q"])
        for k, q in enumerate([HOME_Q + SWING, HOME_Q - 0.5 * SWING, HOME_Q]):
            assert arm.move_j(q, 1.0 + 0.2 * k, 2.0).ok
        rec.stopFileRecording()
        rec.disconnect()


def test_synthetic_fit_is_exact() -> None:
    t = np.arange(0.0, 4.0, 0.002)
    target = np.stack([0.3 * np.sin(2 * np.pi * (0.3 + 0.1 * j) * t) for j in range(6)], axis=1)
    log = JointLog(t, target, target)
    log = JointLog(t, target, simulate(log, TRUE))
    got = fit(log)
    assert got.latency_s == pytest.approx(TRUE.latency_s, abs=1e-3)
    np.testing.assert_allclose(got.bandwidth_hz, TRUE.bandwidth_hz, rtol=1e-3)


@pytest.mark.slow
def test_identification_recovers_injected_latency_and_bandwidth(tmp_path) -> None:
    csv = str(tmp_path / "rtde.csv")
    record(csv, TRUE)
    log = read_rtde_csv(csv)
    got = fit(log)
    assert got.latency_s == pytest.approx(TRUE.latency_s, rel=0.10)
    np.testing.assert_allclose(got.bandwidth_hz, TRUE.bandwidth_hz, rtol=0.10)
    before = tracking_rms(log, simulate(log, None))["rms_rad"]
    after = tracking_rms(log, simulate(log, got))["rms_rad"]
    assert after < before
    out = tmp_path / "params.json"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["replay", csv, "--robot-params", str(out), "--json"]) == 0
    rep = json.loads(buf.getvalue())
    assert rep["fitted"]["latency_s"] == got.latency_s and out.is_file()
    assert rep["after"]["rms_rad"] < rep["before"]["rms_rad"]


def test_shipped_example_log_replays_and_fits(tmp_path) -> None:
    """hardware/examples/emulated_rtde_log.csv (made by the emulator with TRUE injected, 125 Hz)."""
    from pathlib import Path

    from hardware.episode.identify import load_params, write_params

    path = Path(__file__).resolve().parents[1] / "hardware" / "examples" / "emulated_rtde_log.csv"
    log = read_rtde_csv(path)
    got = fit(log)
    assert got.latency_s == pytest.approx(TRUE.latency_s, rel=0.10)
    np.testing.assert_allclose(got.bandwidth_hz, TRUE.bandwidth_hz, rtol=0.10)
    assert fit(log) == got  # same log, same result
    write_params(tmp_path / "p.json", got, {})
    assert load_params(tmp_path / "p.json") == got  # the --robot-params file round-trips


def _write_rrd_without_stream(path) -> None:
    """A valid recording (a dry run's kind) that holds no controller stream."""
    import rerun as rr

    rec = rr.RecordingStream("clutternav_test")
    rec.save(str(path))
    rec.log("events", rr.TextLog("dry run: nothing sent"))
    rec.flush()
    rec.disconnect()


def test_replay_bad_input_is_one_line_exit_2(tmp_path, capsys) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("timestamp,actual_q_0\n0,1\n")
    empty = tmp_path / "empty.rrd"
    _write_rrd_without_stream(empty)
    for args in (["replay", str(tmp_path / "missing.csv")], ["replay", str(bad)],
                 ["replay", str(tmp_path / "run.rrd")], ["replay", str(empty)]):
        assert main(args) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("clutternav replay: error:") and "\n" not in err


def test_servo_filter_is_the_identified_model_and_residual_subtracts_the_twin() -> None:
    """`twin.robot.servo.ServoFilter` (what SimArm applies) and `hardware.episode.identify.simulate` agree; the
    residual of a robot over the twin adds the latency and time-constant differences."""
    from twin.robot.servo import ServoFilter, residual

    t = np.arange(0.0, 1.0, 0.002)
    target = np.stack([0.2 * np.sin(2 * np.pi * 1.0 * t + j) for j in range(6)], axis=1)
    log = JointLog(t, target, np.repeat(target[:1], len(t), axis=0))
    flt = ServoFilter(ServoParams(0.0, TRUE.bandwidth_hz), target[0])
    out = np.array([flt(float(tk), qk) for tk, qk in zip(t, target, strict=True)])
    ref = simulate(JointLog(t, target, np.repeat(target[:1], len(t), axis=0)), ServoParams(0.0, TRUE.bandwidth_hz))
    assert log.t.shape == t.shape
    np.testing.assert_allclose(out[1:], ref[1:], atol=2e-3)  # ZOH vs midpoint input: same model
    twin = ServoParams(0.01, (4.0,) * 6)
    res = residual(ServoParams(0.05, (2.0,) * 6), twin)
    assert res.latency_s == pytest.approx(0.04)
    np.testing.assert_allclose(res.bandwidth_hz, 4.0, rtol=1e-3)  # 1/2 − 1/4 = 1/4: 4 Hz in series
    assert residual(ServoParams(0.0, (100.0,) * 6), twin).bandwidth_hz == (200.0,) * 6  # robot faster: nothing


def test_emulate_servo_arguments_are_checked(capsys) -> None:
    for args in (["emulate", "--servo-bandwidth", "1,2"], ["emulate", "--servo-latency", "0.9"],
                 ["emulate", "--servo-bandwidth", "1,2,3,4,5,x"]):
        assert main(args) == 2
        assert capsys.readouterr().err.strip().count("\n") == 0


def test_controller_stream_round_trips_through_a_recording(tmp_path) -> None:
    """What `clutternav run --rrd` writes (`log_controller_stream`) reads back sample for sample
    (`read_rrd_joints`), so a replay of the .rrd equals a replay of ur_rtde's CSV."""
    import rerun as rr

    from hardware.episode.identify import JointLog, log_controller_stream, log_rows, read_rrd_joints

    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.007, 0.009, 300))
    target = np.cumsum(rng.normal(0, 1e-3, (300, 6)), axis=0)
    log = JointLog(t - t[0], target, target + rng.normal(0, 1e-4, (300, 6)))
    path = tmp_path / "run.rrd"
    rec = rr.RecordingStream("clutternav_test")
    rec.save(str(path))
    log_controller_stream(rec, log_rows(log))
    rec.flush()
    rec.disconnect()
    from twin.viz.readback import read_recording

    back = read_rrd_joints(read_recording(path), path)
    np.testing.assert_allclose(back.t, log.t, atol=1e-9)  # durations are stored as int64 ns
    np.testing.assert_array_equal(back.target, log.target)
    np.testing.assert_array_equal(back.actual, log.actual)

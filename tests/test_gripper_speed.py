"""The 3F's finger speed identified from its status polls (`hardware.episode.gripper_speed`):
exact on a synthetic log, within 10 % of the truth injected into the emulator behind Modbus
(served on a random free loopback address), and loaded by the twin's gripper."""

from __future__ import annotations

import numpy as np
import pytest
from loopback import free_port, fresh_host

from hardware.episode.gripper_speed import GripperSpeed, fit_speed, segment_rates
from twin.errors import DataError

HOST = fresh_host()


def synthetic_log(speed: GripperSpeed, moves: list[tuple[int, int]], hz: float = 100.0) -> list[tuple]:
    """Polls of ideal moves (request, speed byte) from the position the last one reached."""
    log, t, pos = [], 0.0, 0.0
    for request, s in moves:
        rate = speed.rate(s)
        while True:
            log.append((t, request, s, round(pos)))
            if pos == request:
                break
            t += 1.0 / hz
            pos = min(pos + rate / hz, request) if request > pos else max(pos - rate / hz, request)
        t += 0.2
    return log


def test_synthetic_moves_give_back_the_affine_rate() -> None:
    truth = GripperSpeed(70.0, 300.0)
    log = synthetic_log(truth, [(230, 255), (0, 255), (230, 40), (0, 120)])
    assert len(segment_rates(log)) == 4
    got = fit_speed(log)
    assert got.rate_0 == pytest.approx(truth.rate_0, rel=0.02)
    assert got.rate_255 == pytest.approx(truth.rate_255, rel=0.02)
    with pytest.raises(DataError, match="no free finger motion"):
        fit_speed(log[:3])


def test_the_emulators_injected_speed_is_recovered_through_modbus() -> None:
    from hardware.drivers.robotiq3f import Robotiq3F, Robotiq3FConfig
    from hardware.emulate.kinematic_gripper import KinematicGripperConfig, KinematicGripperEmulator
    from hardware.emulate.modbus_gripper import ModbusGripperServer

    cfg = KinematicGripperConfig(activation_s=0.2, mode_change_s=0.1, speed_m_s=(0.0154, 0.077))  # 0.7× nominal
    server = ModbusGripperServer(KinematicGripperEmulator(cfg), host=HOST, port=free_port(HOST)).start()
    try:
        with Robotiq3F(Robotiq3FConfig(HOST, server.port, timeout_s=0.5, poll_hz=100)) as g:
            g.activate(timeout_s=5.0)
            for position, speed in ((230, 255), (0, 255), (230, 60), (0, 140)):
                g.move(position, speed, 100, wait=True, timeout_s=10.0)
            got = fit_speed(list(g.status_log))
    finally:
        server.stop()
    counts_per_m = 255.0 / cfg.stroke_m
    assert got.rate_0 == pytest.approx(cfg.speed_m_s[0] * counts_per_m, rel=0.10)
    assert got.rate_255 == pytest.approx(cfg.speed_m_s[1] * counts_per_m, rel=0.10)


def test_the_twin_gripper_closes_at_the_identified_rate() -> None:
    from twin.robot.sim_gripper import SimGripper
    from twin.sim.scene import Scene

    def close_time(rates: tuple[float, float] | None) -> float:
        scene = Scene.build([], with_robot=True)
        g = SimGripper(scene.model, scene.data, scene.gripper_prefix, scene.step)
        scene.controllers.append(g.update)
        g.rate_per_s = rates
        g.activate()
        t0 = scene.time
        g.move(200, 255, 100, wait=True, timeout_s=5.0)
        return scene.time - t0

    nominal, slow = close_time(None), close_time((30.0, 100.0))  # 200 counts at 100 counts/s: 2 s
    assert slow == pytest.approx(2.0, abs=0.3)
    assert nominal < 0.6 * slow
    assert np.isfinite(nominal)


def test_robot_params_carry_the_gripper_rate_and_refuse_nonsense(tmp_path) -> None:
    import json

    from hardware.episode.gripper_speed import load_gripper_speed
    from hardware.episode.identify import load_params, write_params
    from twin.robot.servo import ServoParams

    path = tmp_path / "robot.json"
    servo = ServoParams(0.03, (8.0, 8.0, 8.0, 10.0, 10.0, 10.0))
    write_params(path, servo, {"note": "test"}, GripperSpeed(70.0, 300.0))
    assert load_params(path) == servo
    assert load_gripper_speed(path) == GripperSpeed(70.0, 300.0)
    write_params(path, servo, {})
    assert load_gripper_speed(path) is None  # a file without a gripper fit: the twin keeps its nominal rate
    data = json.loads(path.read_text())
    data["gripper"] = {"rate_0_counts_s": 300.0, "rate_255_counts_s": 70.0}
    path.write_text(json.dumps(data))
    with pytest.raises(DataError, match="rate_0 <= rate_255"):
        load_gripper_speed(path)

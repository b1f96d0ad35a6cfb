"""`URArm` (ur_rtde) and `SafetyEnvelope` against the UR controller emulator on loopback."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from loopback import fresh_host, silent_host
from requires import require

from hardware.drivers.envelope import EnvelopeViolation, SafetyEnvelope
from hardware.drivers.ur_arm import URArm, URArmConfig
from hardware.emulate.ur_controller import ControllerConfig, EmulatorProcess
from twin.errors import UsageError
from twin.robot.interface import Arm, MotionFailure, MotionRejected
from twin.robot.ur_kinematics import HOME_Q
from twin.sim.physics import TABLE_TOP_Z

require("rtde_control")

HOST = fresh_host()
SILENT = silent_host()  # nothing listens there
TCP_OFFSET = (0.0, 0.0, 0.15, 0.0, 0.0, 0.0)  # a 15 cm tool along flange z


@pytest.fixture(scope="module")
def emu():
    with EmulatorProcess(ControllerConfig(host=HOST)) as process:
        yield process


@pytest.fixture(scope="module")
def arm(emu):
    with URArm(URArmConfig(host=HOST, tcp_offset=TCP_OFFSET)) as a:
        yield a


def _commands(emu) -> list[int]:
    return list(emu.info()["commands"])


def test_urarm_is_an_arm_and_reports_state(arm: URArm):
    assert isinstance(arm, Arm)
    assert arm.robot_mode() == 7 and arm.safety_mode() == 1
    assert arm.program_running() and not arm.is_protective_stopped()
    np.testing.assert_allclose(arm.actual_q(), HOME_Q, atol=1e-9)


def _settled(read, goal: np.ndarray, tol: float = 1e-4, within_s: float = 1.0) -> np.ndarray:
    """The reading once it lies within ``tol`` of ``goal`` (polled for ``within_s``), else the last one.

    The motion ends on the control session; the receive session's 500 Hz stream can deliver the
    arm's final cycles a few packets later on a loaded machine (the driver's own arrival check
    allows 1e-3). The emulated arm lands exactly, so the reading must settle to 1e-4.
    """
    t_end = time.perf_counter() + within_s
    while True:
        now = np.asarray(read())
        if np.max(np.abs(now - goal)) <= tol or time.perf_counter() > t_end:
            return now
        time.sleep(0.01)


def test_move_j_and_move_l_land_on_targets(arm):
    q = HOME_Q + np.array([0.3, -0.2, 0.3, 0.0, 0.0, 0.4])
    result = arm.move_j(q, 1.5, 3.0)
    assert result.ok and result.duration_s > 0.1
    np.testing.assert_allclose(_settled(arm.actual_q, q), q, atol=1e-4)
    pose = arm.actual_tcp_pose()
    goal = pose + np.array([0.03, 0.02, -0.05, 0.0, 0.0, 0.0])
    result = arm.move_l(goal, 0.25, 1.2)
    assert result.ok
    np.testing.assert_allclose(_settled(lambda: arm.actual_tcp_pose()[:3], goal[:3]), goal[:3], atol=1e-4)


@pytest.mark.parametrize(
    ("change", "limit"),
    [
        ({"z": TABLE_TOP_Z + 0.001}, "minimum TCP height"),
        ({"x": 2.0}, "workspace box"),
        ({"speed": 2.0}, "TCP speed cap"),
        ({"accel": 50.0}, "TCP acceleration cap"),
    ],
)
def test_envelope_refuses_move_l_before_sending(emu, arm, change, limit):
    sent = _commands(emu)
    pose = arm.actual_tcp_pose()
    if "z" in change:
        pose[2] = change["z"]
    if "x" in change:
        pose[0] = change["x"]
    with pytest.raises(EnvelopeViolation, match=limit):
        arm.move_l(pose, change.get("speed", 0.25), change.get("accel", 1.2))
    assert _commands(emu) == sent  # nothing reached the controller


def test_envelope_refuses_move_j_beyond_joint_limits_or_through_the_table(emu, arm):
    sent = _commands(emu)
    q = arm.actual_q()
    q[2] = 3.5  # the elbow's own limit is ±π: a typed failure, as on the twin (tests/test_contract.py)
    res = arm.move_j(q)
    assert not res.ok and res.failure == MotionFailure.JOINT_LIMIT
    # an envelope tighter than the arm refuses what the arm could do
    tight = SafetyEnvelope(joint_lower=(-3.0,) * 6, joint_upper=(3.0,) * 6)
    q[2] = 3.1
    with pytest.raises(EnvelopeViolation, match="joint limit: joint 2"):
        tight.check_move_j(q, 1.0, 1.0)
    down = HOME_Q.copy()
    down[1] = 0.4  # upper arm horizontal, forearm down: the tool ends 6 cm under the table top
    with pytest.raises(EnvelopeViolation, match="minimum TCP height: move_j TCP path"):
        arm.move_j(down)
    with pytest.raises(MotionRejected, match="joint speed cap"):
        arm.move_j(arm.actual_q(), 3.0)
    assert _commands(emu) == sent


def test_envelope_validates_itself():
    with pytest.raises(UsageError, match="workspace_min must be below"):
        SafetyEnvelope(workspace_min=(0.0, 0.0, 1.0), workspace_max=(1.0, 1.0, 0.5))


def test_stop_from_another_thread_ends_the_motion(arm):
    q0 = arm.actual_q()
    far = q0.copy()
    far[0] -= 1.2
    threading.Timer(0.25, arm.stop).start()
    t0 = time.perf_counter()
    result = arm.move_j(far, 0.6, 2.0)
    assert result.failure == MotionFailure.STOPPED
    assert time.perf_counter() - t0 < 1.5
    assert abs(arm.actual_q()[0] - far[0]) > 0.3
    assert arm.move_j(q0, 1.5, 3.0).ok  # the arm still takes commands


def test_protective_stop_is_reported_within_bounded_time_and_recovered(emu, arm):
    q0 = arm.actual_q()
    goal = q0.copy()
    goal[0] += 1.0
    emu.protective_stop(delay_s=0.2)
    t0 = time.perf_counter()
    result = arm.move_j(goal, 0.5, 2.0)
    assert result.failure == MotionFailure.PROTECTIVE_STOP
    assert time.perf_counter() - t0 < 1.0
    assert arm.is_protective_stopped() and arm.safety_mode() == 3
    assert arm.move_j(q0).failure == MotionFailure.PROTECTIVE_STOP  # refused, not hung
    assert arm.recover(timeout_s=3.0)
    assert arm.move_j(q0, 1.5, 3.0).ok


def test_dry_run_plans_and_logs_without_a_controller(caplog):
    arm = URArm(URArmConfig(host=SILENT), dry_run=True).connect()
    caplog.set_level("INFO", logger="hardware.drivers.ur_arm")
    goal = arm.actual_tcp_pose()
    goal[2] -= 0.1
    assert arm.move_l(goal, 0.25, 1.2).ok
    q = HOME_Q + 0.2
    assert arm.move_j(q).ok
    assert [m.kind for m in arm.planned] == ["move_l", "move_j"]
    assert arm.planned[0].duration_s == pytest.approx(0.1 / 0.25 + 0.25 / 1.2)
    np.testing.assert_allclose(arm.actual_q(), q)
    assert "dry run move_l" in caplog.text
    with pytest.raises(EnvelopeViolation):
        arm.move_l(np.array([2.0, 0.0, 0.3, 0.0, 3.14, 0.0]))


def test_unreachable_controller_fails_fast():
    t0 = time.perf_counter()
    with pytest.raises(ConnectionError, match="unreachable"):
        URArm(URArmConfig(host=SILENT, connect_timeout_s=0.5)).connect()
    assert time.perf_counter() - t0 < 2.0


def test_dropped_connection_ends_the_motion_with_connection_failure():
    host = fresh_host()
    with EmulatorProcess(ControllerConfig(host=host)) as emu:
        arm = URArm(URArmConfig(host=host)).connect()
        goal = arm.actual_q()
        goal[0] += 1.0
        emu.drop_connection(refuse_s=2.0, delay_s=0.2)
        t0 = time.perf_counter()
        result = arm.move_j(goal, 0.5, 2.0)
        assert result.failure == MotionFailure.CONNECTION
        assert time.perf_counter() - t0 < 1.5
        assert arm.link_lost
        assert arm.move_j(goal).failure == MotionFailure.CONNECTION  # nothing sent any more
        arm.close()

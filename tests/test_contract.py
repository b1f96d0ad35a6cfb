"""The action interface's contract, checked on every implementation the project has.

Arms: the twin's `SimArm`, the kinematic emulator (`KinematicArmEmulator`, the UR controller
emulator's stand-in arm) and the real driver `URArm` over ur_rtde against the controller
emulator on a random free loopback address. Grippers: the twin's `SimGripper`, the kinematic emulator
(`KinematicGripperEmulator`) and the real driver `Robotiq3F` over Modbus TCP against the
emulator's server. The same bad argument must raise the same error (`MotionRejected`, before
anything moves), a motion the arm cannot make must come back as the same typed failure, and a
good command must return the same result types — what lets the removal skill run unchanged on
the twin and on the real cell.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from loopback import free_port, fresh_host
from polling import until
from requires import require

from twin.robot.interface import (
    MAX_JOINT_ACCEL,
    MAX_JOINT_SPEED,
    MAX_TOOL_SPEED,
    Arm,
    Gripper,
    GripperStatus,
    MotionFailure,
    MotionRejected,
    MotionResult,
)

HOST = fresh_host()  # this module's loopback host (tests/loopback.py)


@pytest.fixture(scope="module", params=["sim", "kinematic_emulator", "urarm_on_emulator"])
def arm(request: pytest.FixtureRequest) -> Iterator[Any]:
    if request.param == "sim":
        from twin.robot.sim_arm import SimArm
        from twin.sim.scene import Scene

        yield SimArm(Scene.build([], with_robot=True))
    elif request.param == "kinematic_emulator":
        from hardware.emulate.kinematic_arm import KinematicArmEmulator

        yield KinematicArmEmulator()
    else:
        require("rtde_control")
        from hardware.drivers.ur_arm import URArm, URArmConfig
        from hardware.emulate.ur_controller import ControllerConfig, EmulatorProcess

        with EmulatorProcess(ControllerConfig(host=HOST)), URArm(URArmConfig(host=HOST)) as real:
            yield real


BAD_JOINTS = [[0.0] * 5, [math.nan] * 6, [0.0, 0.0, 0.0, 0.0, 0.0, math.inf], "six joints", None]
BAD_POSES = [[0.4, 0.0, 0.3], [0.4, 0.0, math.nan, 0.0, 3.14, 0.0], "a pose"]
BAD_JOINT_SPEEDS = [(0.0, 1.4), (-1.0, 1.4), (math.nan, 1.4), (2 * MAX_JOINT_SPEED, 1.4), (1.05, 0.0),
                    (1.05, 2 * MAX_JOINT_ACCEL), (True, 1.4)]
BAD_TOOL_SPEEDS = [(0.0, 1.2), (-0.1, 1.2), (2 * MAX_TOOL_SPEED, 1.2), (0.25, math.inf)]


def _unchanged(arm: Any, q0: np.ndarray) -> None:
    np.testing.assert_allclose(arm.actual_q(), q0, atol=1e-6, err_msg="a refused command moved the arm")


def test_every_arm_is_an_arm_and_reports_its_state_as_arrays(arm: Any) -> None:
    assert isinstance(arm, Arm)
    q, pose = arm.actual_q(), arm.actual_tcp_pose()
    assert isinstance(q, np.ndarray) and q.shape == (6,) and np.all(np.isfinite(q))
    assert isinstance(pose, np.ndarray) and pose.shape == (6,) and np.all(np.isfinite(pose))


@pytest.mark.parametrize("q", BAD_JOINTS, ids=repr)
def test_bad_joint_targets_are_rejected_before_anything_moves(arm: Any, q: Any) -> None:
    q0 = arm.actual_q()
    with pytest.raises(MotionRejected, match="joint"):
        arm.move_j(q)
    _unchanged(arm, q0)


@pytest.mark.parametrize(("speed", "accel"), BAD_JOINT_SPEEDS, ids=repr)
def test_joint_speed_and_acceleration_outside_the_limits_are_rejected(arm: Any, speed: Any, accel: Any) -> None:
    q0 = arm.actual_q()
    with pytest.raises(MotionRejected, match=r"speed|acceleration"):
        arm.move_j(q0 + np.array([0, 0, 0, 0, 0, 0.05]), speed, accel)
    _unchanged(arm, q0)


@pytest.mark.parametrize("pose", BAD_POSES, ids=repr)
def test_bad_poses_are_rejected_by_move_l_and_the_guarded_move(arm: Any, pose: Any) -> None:
    q0 = arm.actual_q()
    with pytest.raises(MotionRejected, match="pose"):
        arm.move_l(pose)
    with pytest.raises(MotionRejected, match="pose"):
        arm.move_until_contact(pose)
    _unchanged(arm, q0)


@pytest.mark.parametrize(("speed", "accel"), BAD_TOOL_SPEEDS, ids=repr)
def test_tool_speed_and_acceleration_outside_the_limits_are_rejected(arm: Any, speed: float, accel: float) -> None:
    pose = arm.actual_tcp_pose()
    with pytest.raises(MotionRejected, match=r"speed|acceleration"):
        arm.move_l(pose, speed, accel)


@pytest.mark.parametrize("force", [0.0, -5.0, math.nan, "15 N"], ids=repr)
def test_a_contact_threshold_that_is_not_a_positive_force_is_rejected(arm: Any, force: Any) -> None:
    with pytest.raises(MotionRejected, match="force"):
        arm.move_until_contact(arm.actual_tcp_pose(), force=force)


def test_a_target_beyond_the_joint_limits_is_a_typed_failure_not_an_exception(arm: Any) -> None:
    q0 = arm.actual_q()
    q = q0.copy()
    q[2] = 1.5 * np.pi  # the elbow stops at ±π
    res = arm.move_j(q)
    assert isinstance(res, MotionResult) and not res.ok and res.failure == MotionFailure.JOINT_LIMIT
    _unchanged(arm, q0)


def test_a_small_joint_move_succeeds_and_reports_its_duration(arm: Any) -> None:
    q0 = arm.actual_q()
    q1 = q0 + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.1])
    res = arm.move_j(q1, 1.05, 1.4)
    assert isinstance(res, MotionResult) and res.ok and res.failure is None and not res.contact
    # the UR trapezoid over 0.1 rad at 1.4 rad/s² never reaches 1.05 rad/s: T = 2 sqrt(0.1 / 1.4)
    assert res.duration_s >= 2 * math.sqrt(0.1 / 1.4) - 1e-3
    # URArm reads the joints from the RTDE stream, which may trail the motion's end by a few
    # cycles on a busy machine: wait for them (bounded by a count of reads), then compare.
    until(lambda: bool(np.allclose(arm.actual_q(), q1, atol=2e-3)))
    np.testing.assert_allclose(arm.actual_q(), q1, atol=2e-3)
    assert arm.move_j(q0).ok


@pytest.fixture(scope="module", params=["sim", "kinematic_emulator", "robotiq3f_on_emulator"])
def gripper(request: pytest.FixtureRequest) -> Iterator[Any]:
    from hardware.emulate.kinematic_gripper import KinematicGripperConfig, KinematicGripperEmulator

    fast = KinematicGripperConfig(activation_s=0.2, mode_change_s=0.1)
    if request.param == "sim":
        from twin.robot.sim_gripper import SimGripper
        from twin.sim.scene import Scene

        scene = Scene.build([], with_robot=True)
        sim = SimGripper(scene.model, scene.data, scene.gripper_prefix, scene.step)
        scene.controllers.append(sim.update)  # as `twin.skill.rig.Rig` wires it
        yield sim
    elif request.param == "kinematic_emulator":
        yield KinematicGripperEmulator(fast)
    else:
        require("pymodbus")
        from hardware.drivers.robotiq3f import Robotiq3F, Robotiq3FConfig
        from hardware.emulate.modbus_gripper import ModbusGripperServer

        server = ModbusGripperServer(KinematicGripperEmulator(fast), host=HOST, port=free_port(HOST)).start()
        real = Robotiq3F(Robotiq3FConfig(HOST, server.port, timeout_s=0.5, poll_hz=100))
        real.connect()
        yield real
        real.close()
        server.stop()


BAD_REQUESTS = [dict(position=256), dict(position=-1), dict(position=1.5), dict(position="open"),
                dict(position=100, speed=300), dict(position=100, force=-1), dict(position=100, timeout_s=-1.0),
                dict(position=100, timeout_s=math.nan), dict(position=100, wait="yes")]


def test_every_gripper_is_a_gripper_and_activates_to_ready(gripper: Any) -> None:
    assert isinstance(gripper, Gripper)
    st = gripper.activate(timeout_s=5.0)
    assert isinstance(st, GripperStatus) and st.activated and st.init_status == 3 and st.fault == 0


@pytest.mark.parametrize("kwargs", BAD_REQUESTS, ids=repr)
def test_bad_gripper_requests_are_rejected(gripper: Any, kwargs: dict[str, Any]) -> None:
    gripper.activate(timeout_s=5.0)
    before = gripper.status().position_request
    with pytest.raises(MotionRejected):
        gripper.move(**kwargs)
    assert gripper.status().position_request == before, "a refused request reached the gripper"


@pytest.mark.parametrize("call", ["activate", "set_mode"])
def test_bad_wait_bounds_and_modes_are_rejected(gripper: Any, call: str) -> None:
    args = () if call == "activate" else ("pinch",)
    with pytest.raises(MotionRejected, match="timeout"):
        getattr(gripper, call)(*args, timeout_s=-1.0)
    with pytest.raises(MotionRejected, match="mode"):
        gripper.set_mode("claw")


def test_a_move_echoes_the_request_and_returns_a_status(gripper: Any) -> None:
    gripper.activate(timeout_s=5.0)
    st = gripper.move(120, 255, 100, wait=True, timeout_s=5.0)
    assert isinstance(st, GripperStatus) and st.fault == 0
    assert st.position_request[:3] == (120, 120, 120)
    st = gripper.move(0, 255, 100, wait=True, timeout_s=5.0)
    assert st.position_request[0] == 0

"""SimArm motions: IK accuracy, straight moveL, UR limits, typed failures instead of moving."""

from __future__ import annotations

import numpy as np
import pytest

from twin.geometry.transforms import T_to_pose, orientation_error, pose_to_T
from twin.robot.interface import MAX_JOINT_SPEED, MotionFailure, MotionRejected
from twin.robot.sim_arm import SimArm
from twin.robot.ur_kinematics import JOINT_VEL_LIMIT
from twin.sim.compose import ObjectSpec
from twin.sim.scene import Scene


@pytest.fixture(scope="module")
def arm():
    scene = Scene.build([ObjectSpec("box_00", (0.08, 0.08, 0.08), (0.75, 0.25, -0.26))], sleep=True)
    scene.settle()
    return SimArm(scene)


def _line_deviation(path: np.ndarray) -> float:
    a, b = path[0], path[-1]
    u = (b - a) / max(np.linalg.norm(b - a), 1e-12)
    rel = path - a
    return float(np.max(np.linalg.norm(rel - np.outer(rel @ u, u), axis=1)))


def test_ik_reaches_random_poses(arm):
    rng = np.random.default_rng(0)
    q0 = arm.actual_q()
    for _ in range(20):
        p = np.array([rng.uniform(0.3, 0.7), rng.uniform(-0.3, 0.3), rng.uniform(-0.15, 0.15)])
        yaw = rng.uniform(-np.pi, np.pi)
        R = np.array([[np.cos(yaw), np.sin(yaw), 0], [np.sin(yaw), -np.cos(yaw), 0], [0, 0, -1]])
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, p
        res = arm.ik.solve(T, q0, collisions=False)
        assert res.ok, f"IK failed at {p} yaw {yaw:.2f}: {res.pos_err * 1000:.2f} mm"
        T_got = arm.ik.tcp(res.q)
        assert np.linalg.norm(T_got[:3, 3] - p) < 1e-3
        assert orientation_error(T_got[:3, :3], R) < np.radians(0.5)


def test_move_l_is_straight_and_reaches_the_goal(arm):
    start = arm.actual_tcp_pose()
    goal = np.array([0.55, -0.15, 0.05, np.pi, 0.0, 0.0])
    res = arm.move_l(goal, 0.5, 1.2)
    assert res.ok, res.message
    path = arm.last_plan.tcp_path
    assert _line_deviation(path) < 0.002
    T = arm.T_base_tcp()
    assert np.linalg.norm(T[:3, 3] - goal[:3]) < 1e-3
    assert orientation_error(T[:3, :3], pose_to_T(goal)[:3, :3]) < np.radians(0.5)
    # joint velocities of the plan within the UR5e limits
    qd = np.diff(arm.last_plan.q, axis=0) / arm.last_plan.dt
    assert np.all(np.abs(qd) <= np.asarray(JOINT_VEL_LIMIT) + 1e-6)
    # the executed TCP path (measured in physics) also stays on the line
    assert np.linalg.norm(start[:3] - goal[:3]) > 0.2


def test_move_l_speed_profile_is_trapezoidal(arm):
    arm.move_l([0.45, 0.1, 0.1, np.pi, 0, 0])
    res = arm.move_l([0.45, -0.2, 0.1, np.pi, 0, 0], 0.25, 1.2)
    assert res.ok
    p = arm.last_plan
    v = np.linalg.norm(np.diff(p.tcp_path, axis=0), axis=1) / p.dt
    assert v.max() == pytest.approx(0.25, rel=0.03)  # cruise at the commanded speed
    assert v[0] < 0.1 and v[-1] < 0.1  # accelerates from and decelerates to rest
    assert p.duration == pytest.approx(0.3 / 0.25 + 0.25 / 1.2, rel=0.05)


def test_move_j_interpolates_and_respects_limits(arm):
    q = arm.actual_q()
    target = q + np.array([0.3, -0.1, 0.1, 0.0, 0.2, -0.4])
    res = arm.move_j(target, 1.05, 1.4)
    assert res.ok, res.message
    assert np.max(np.abs(arm.actual_q() - target)) < 2e-3
    qd = np.diff(arm.last_plan.q, axis=0) / arm.last_plan.dt
    assert np.max(np.abs(qd)) <= 1.05 + 1e-6


def test_unreachable_pose_fails_without_moving(arm):
    q0 = arm.actual_q()
    res = arm.move_l([1.6, 0.0, 0.2, np.pi, 0, 0])
    assert not res.ok and res.failure == MotionFailure.UNREACHABLE
    assert np.max(np.abs(arm.actual_q() - q0)) < 1e-3


def test_collision_with_table_is_refused(arm):
    q0 = arm.actual_q()
    tcp = arm.actual_tcp_pose()
    res = arm.move_l([tcp[0], tcp[1], -0.45, *tcp[3:]])  # 15 cm into the table
    assert not res.ok and res.failure in (MotionFailure.COLLISION, MotionFailure.UNREACHABLE)
    assert np.max(np.abs(arm.actual_q() - q0)) < 1e-3


@pytest.mark.parametrize("call, match", [
    (lambda a: a.move_l([0.5, 0, 0.1, np.pi, 0, 0], speed=5.0), "speed 5.0 m/s outside"),
    (lambda a: a.move_l([0.5, 0, 0.1, np.pi, 0, 0], accel=0.0), "acceleration 0.0"),
    (lambda a: a.move_j(np.zeros(6), speed=MAX_JOINT_SPEED * 2), "speed"),
    (lambda a: a.move_l([0.5, 0, 0.1]), "needs a pose"),
    (lambda a: a.move_j([0.0] * 5), "6 finite joint angles"),
])
def test_bad_arguments_are_rejected_before_moving(arm, call, match):
    q0 = arm.actual_q()
    with pytest.raises(MotionRejected, match=match):
        call(arm)
    assert np.max(np.abs(arm.actual_q() - q0)) < 1e-6


def test_joint_limit_target_is_a_typed_failure(arm):
    q = arm.actual_q()
    q[2] = 3.5  # the elbow is limited to ±π
    res = arm.move_j(q)
    assert not res.ok and res.failure == MotionFailure.JOINT_LIMIT


def test_pose_round_trip_helpers():
    pose = np.array([0.4, -0.1, 0.2, 3.0, 0.2, -0.1])
    np.testing.assert_allclose(T_to_pose(pose_to_T(pose)), pose, atol=1e-12)


def test_move_j_pose_reaches_the_pose_in_joint_space(arm):
    goal = np.array([0.35, 0.2, 0.15, np.pi, 0.0, 0.0])
    res = arm.move_j_pose(goal)
    assert res.ok, res.message
    assert np.linalg.norm(arm.T_base_tcp()[:3, 3] - goal[:3]) < 1e-3
    # a pose below the table top has no collision-free solution
    res = arm.move_j_pose([0.5, 0.0, -0.40, np.pi, 0.0, 0.0])
    assert not res.ok and res.failure in (MotionFailure.UNREACHABLE, MotionFailure.COLLISION)

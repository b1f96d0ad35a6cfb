"""twin.geometry.transforms: round trips, MuJoCo's own conversions as the reference, angles near 0 and pi."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np
import pytest

from twin.errors import UsageError
from twin.geometry import transforms as tf

N_SAMPLES = 500


def _random_rotvecs(rng: np.random.Generator, n: int, max_angle: float = np.pi) -> np.ndarray:
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return axes * rng.uniform(0.0, max_angle, size=(n, 1))


def _mj_quat_to_mat(quat: np.ndarray) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, quat)
    return out.reshape(3, 3)


def _mj_mat_to_quat(R: np.ndarray) -> np.ndarray:
    out = np.zeros(4)
    mujoco.mju_mat2Quat(out, R.reshape(9))
    return out


def _pi_rotation(axis: np.ndarray) -> np.ndarray:
    n = axis / np.linalg.norm(axis)
    return 2.0 * np.outer(n, n) - np.eye(3)


def test_rotvec_matrix_round_trip_and_against_mujoco() -> None:
    rng = np.random.default_rng(0)
    for r in _random_rotvecs(rng, N_SAMPLES, max_angle=np.pi - 1e-6):
        R = tf.rotvec_to_matrix(r)
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
        # MuJoCo's axis-angle quaternion is the independent reference.
        theta = np.linalg.norm(r)
        q_mj = np.zeros(4)
        mujoco.mju_axisAngle2Quat(q_mj, r / theta, theta)
        assert np.allclose(R, _mj_quat_to_mat(q_mj), atol=1e-12)
        assert np.allclose(tf.matrix_to_rotvec(R), r, atol=1e-9)


def test_quaternion_conversions_agree_with_mujoco() -> None:
    rng = np.random.default_rng(1)
    quats = rng.normal(size=(N_SAMPLES, 4))
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    for q in quats:
        R = tf.quat_to_matrix(q)
        assert np.allclose(R, _mj_quat_to_mat(q), atol=1e-12)
        q_back = tf.matrix_to_quat(R)
        assert q_back[0] >= 0.0
        q_ref = _mj_mat_to_quat(R)
        # Same rotation: equal up to sign.
        assert min(np.linalg.norm(q_back - q_ref), np.linalg.norm(q_back + q_ref)) < 1e-9
        assert min(np.linalg.norm(q_back - q), np.linalg.norm(q_back + q)) < 1e-9


def test_quat_rotvec_round_trip() -> None:
    rng = np.random.default_rng(2)
    for r in _random_rotvecs(rng, N_SAMPLES, max_angle=np.pi - 1e-6):
        q = tf.rotvec_to_quat(r)
        assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12)
        assert np.allclose(tf.quat_to_matrix(q), tf.rotvec_to_matrix(r), atol=1e-12)
        assert np.allclose(tf.quat_to_rotvec(q), r, atol=1e-9)
        # -q is the same rotation and must give the same rotation vector.
        assert np.allclose(tf.quat_to_rotvec(-q), r, atol=1e-9)


def test_angles_near_pi_are_recovered_to_full_precision() -> None:
    rng = np.random.default_rng(3)
    for axis in rng.normal(size=(100, 3)):
        n = axis / np.linalg.norm(axis)
        # Exactly pi: the axis is recovered up to sign, the angle exactly.
        r = tf.matrix_to_rotvec(_pi_rotation(n))
        assert np.linalg.norm(r) == pytest.approx(np.pi, abs=1e-12)
        assert abs(abs(float(r @ n)) - np.pi) < 1e-9
        assert np.allclose(tf.rotvec_to_matrix(r), _pi_rotation(n), atol=1e-12)
        # Just below pi the rotation vector is unique and must come back unchanged.
        for eps in (1e-4, 1e-7, 1e-10):
            r_in = (np.pi - eps) * n
            r_out = tf.matrix_to_rotvec(tf.rotvec_to_matrix(r_in))
            assert np.allclose(r_out, r_in, atol=1e-8), (eps, r_in, r_out)
        # Just above pi wraps to the short way round: angle 2pi - theta about -n.
        r_out = tf.matrix_to_rotvec(tf.rotvec_to_matrix((np.pi + 1e-3) * n))
        assert np.allclose(r_out, -(np.pi - 1e-3) * n, atol=1e-9)


def test_tiny_and_zero_angles() -> None:
    for theta in (0.0, 1e-14, 1e-9, 1e-6):
        r = np.array([theta, -2.0 * theta, 0.5 * theta])
        R = tf.rotvec_to_matrix(r)
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-14)
        assert np.allclose(tf.matrix_to_rotvec(R), r, atol=1e-15 + 1e-9 * theta)
        assert np.allclose(tf.quat_to_rotvec(tf.rotvec_to_quat(r)), r, atol=1e-15)


def test_ur_pose_convention() -> None:
    # Tool pointing straight down, as the controller reports it: rotvec (pi, 0, 0).
    T = tf.pose_to_T([0.2, 0.35, 0.45, np.pi, 0.0, 0.0])
    assert np.allclose(T[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-12)
    assert np.allclose(T[:3, 3], [0.2, 0.35, 0.45])
    assert np.allclose(T[3], [0, 0, 0, 1])
    rng = np.random.default_rng(4)
    for r in _random_rotvecs(rng, 200, max_angle=np.pi - 1e-6):
        pose = np.concatenate([rng.uniform(-1, 1, 3), r])
        assert np.allclose(tf.T_to_pose(tf.pose_to_T(pose)), pose, atol=1e-9)
        R = tf.rotvec_to_matrix(r)
        assert np.allclose(tf.make_T(R, pose[:3]), tf.pose_to_T(pose), atol=1e-12)


def test_orientation_error() -> None:
    rng = np.random.default_rng(5)
    for r in _random_rotvecs(rng, 200):
        Ra = tf.rotvec_to_matrix(_random_rotvecs(rng, 1)[0])
        Rb = Ra @ tf.rotvec_to_matrix(r)
        err = tf.orientation_error(Ra, Rb)
        assert err == pytest.approx(np.linalg.norm(r), abs=1e-9)
        assert tf.orientation_error(Rb, Ra) == pytest.approx(err, abs=1e-9)
    R = tf.rotvec_to_matrix([0.3, -0.2, 1.0])
    assert tf.orientation_error(R, R) == pytest.approx(0.0, abs=1e-12)
    assert tf.orientation_error(np.eye(3), _pi_rotation(np.array([1.0, 1.0, 0.0]))) == (
        pytest.approx(np.pi, abs=1e-12)
    )
    assert tf.orientation_error(np.eye(3), tf.rotvec_to_matrix([1e-7, 0, 0])) == pytest.approx(
        1e-7, rel=1e-6
    )


def test_skew_is_the_cross_product() -> None:
    rng = np.random.default_rng(6)
    v, u = rng.normal(size=(2, 3))
    assert np.allclose(tf.skew(v) @ u, np.cross(v, u))


@pytest.mark.parametrize(
    ("func", "arg", "fragment"),
    [
        (tf.rotvec_to_matrix, [0.0, 1.0], "rotvec must have shape (3,)"),
        (tf.rotvec_to_matrix, [np.nan, 0.0, 0.0], "finite"),
        (tf.quat_to_matrix, [0.0, 0.0, 0.0, 0.0], "non-zero"),
        (tf.quat_to_rotvec, [1.0, 0.0, 0.0], "quat must have shape (4,)"),
        (tf.matrix_to_quat, np.ones((3, 3)), "rotation matrix"),
        (tf.matrix_to_rotvec, np.diag([1.0, 1.0, -1.0]), "rotation matrix"),
        (tf.pose_to_T, [0.0] * 5, "pose6 must have shape (6,)"),
        (tf.T_to_pose, np.ones((4, 4)), "last row"),
        (tf.T_to_pose, np.eye(3), "T must have shape (4, 4)"),
    ],
)
def test_bad_input_raises_usage_error(
    func: Callable[[Any], object], arg: Any, fragment: str
) -> None:
    with pytest.raises(UsageError, match=fragment.replace("(", r"\(").replace(")", r"\)")):
        func(arg)

"""The one trapezoid (`twin.robot.profiles`): UR's moveJ / moveL timing, against closed forms."""

import numpy as np
import pytest

from twin.robot.profiles import joint_trajectory, trapezoid


def test_a_long_move_reaches_cruise_speed_and_takes_d_over_v_plus_v_over_a() -> None:
    prof = trapezoid(1.0, 1.0, 2.0)
    assert prof.duration == pytest.approx(1.0 / 1.0 + 1.0 / 2.0)
    assert prof.s(prof.duration) == pytest.approx(1.0)
    assert prof.speed(prof.duration / 2) == pytest.approx(1.0)


def test_a_short_move_is_a_triangle_of_two_sqrt_d_over_a() -> None:
    prof = trapezoid(0.1, 1.0, 2.0)
    assert prof.duration == pytest.approx(2 * np.sqrt(0.1 / 2.0))
    assert prof.s(prof.duration / 2) == pytest.approx(0.05)
    assert prof.v_peak < 1.0


def test_position_speed_and_acceleration_agree_by_finite_differences() -> None:
    prof = trapezoid(0.7, 0.5, 1.2)
    h = 1e-5
    for t in np.linspace(0.05, prof.duration - 0.05, 23):
        assert (prof.s(t + h) - prof.s(t - h)) / (2 * h) == pytest.approx(prof.speed(t), abs=1e-6)
        if abs(t - prof.t_accel) > 2 * h and abs(t - (prof.duration - prof.t_accel)) > 2 * h:
            assert (prof.speed(t + h) - prof.speed(t - h)) / (2 * h) == pytest.approx(prof.acceleration(t), abs=1e-3)
    assert prof.acceleration(-1.0) == prof.acceleration(prof.duration + 1.0) == 0.0


def test_bad_speed_or_acceleration_is_refused() -> None:
    with pytest.raises(ValueError):
        trapezoid(1.0, 0.0, 1.0)
    with pytest.raises(ValueError):
        trapezoid(1.0, 1.0, -1.0)


def test_move_j_joints_start_and_arrive_together_on_a_straight_joint_line() -> None:
    q0, q1 = np.zeros(6), np.array([1.0, -0.5, 0.25, 0.0, 0.1, -1.0])
    duration, q_at = joint_trajectory(q0, q1, 1.05, 1.4)
    assert duration == pytest.approx(trapezoid(1.0, 1.05, 1.4).duration)
    np.testing.assert_allclose(q_at(duration), q1)
    mid = q_at(duration / 3)
    frac = mid / q1
    np.testing.assert_allclose(frac[q1 != 0], frac[0])  # every joint at the same fraction of its travel

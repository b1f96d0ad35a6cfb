"""Trapezoidal speed profiles (UR's moveJ / moveL timing), as pure functions.

A move of length ``L`` with cruise speed ``v`` and acceleration ``a`` accelerates for
``t_a = v/a`` (or a triangular profile with peak ``sqrt(a L)`` when ``L < v²/a``), cruises, and
decelerates symmetrically. `trapezoid(L, v, a)` returns the duration and a function
``s(t) -> (position along the move, speed)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Trapezoid:
    length: float  # path length (m or rad)
    v_peak: float  # reached speed
    accel: float
    t_accel: float  # duration of the acceleration (and deceleration) phase
    duration: float

    def s(self, t: float) -> float:
        """Distance travelled at time ``t`` (clamped to [0, duration])."""
        t = min(max(t, 0.0), self.duration)
        a, v, ta, T = self.accel, self.v_peak, self.t_accel, self.duration
        if t < ta:
            return 0.5 * a * t * t
        if t <= T - ta:
            return 0.5 * a * ta * ta + v * (t - ta)
        tr = T - t
        return self.length - 0.5 * a * tr * tr

    def speed(self, t: float) -> float:
        t = min(max(t, 0.0), self.duration)
        if t < self.t_accel:
            return self.accel * t
        if t <= self.duration - self.t_accel:
            return self.v_peak
        return self.accel * (self.duration - t)

    def acceleration(self, t: float) -> float:
        """Signed acceleration at ``t``: ``+accel``, 0 while cruising, ``-accel``; 0 outside."""
        if t < 0.0 or t > self.duration:
            return 0.0
        if t < self.t_accel:
            return self.accel
        if t <= self.duration - self.t_accel:
            return 0.0
        return -self.accel


def trapezoid(length: float, speed: float, accel: float) -> Trapezoid:
    """Time-optimal trapezoid for a move of ``length`` ≥ 0 within ``speed`` and ``accel`` > 0."""
    if speed <= 0 or accel <= 0:
        raise ValueError("speed and acceleration must be positive")
    length = abs(float(length))
    if length == 0.0:
        return Trapezoid(0.0, 0.0, accel, 0.0, 0.0)
    if length < speed * speed / accel:  # triangular: never reaches cruise speed
        v = float(np.sqrt(accel * length))
        ta = v / accel
        return Trapezoid(length, v, accel, ta, 2 * ta)
    ta = speed / accel
    return Trapezoid(length, speed, accel, ta, ta + length / speed)


def joint_trajectory(
    q0: np.ndarray, q1: np.ndarray, speed: float, accel: float
) -> tuple[float, Callable[[float], np.ndarray]]:
    """UR-style moveJ: the joint with the largest travel moves on the trapezoid, every other
    joint is scaled to arrive at the same time (straight line in joint space)."""
    dq = np.asarray(q1, float) - np.asarray(q0, float)
    lead = float(np.max(np.abs(dq))) if dq.size else 0.0
    prof = trapezoid(lead, speed, accel)

    def q_at(t: float) -> np.ndarray:
        frac = prof.s(t) / lead if lead > 0 else 1.0
        return np.asarray(q0, float) + frac * dq

    return prof.duration, q_at

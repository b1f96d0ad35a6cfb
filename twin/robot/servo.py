"""The arm's servo model between the commanded joints and the joints: latency + first order.

``q̇_j(t) = ω_j (q_cmd,j(t − L) − q_j(t))``, ``ω_j = 2π f_j`` (rad/s), ``L`` the command latency
(s); joints in rad. `ServoParams` holds ``L`` and ``f`` (Hz; None: ideal, the joints are the
command). `ServoFilter` applies the model to a command stream sampled at increasing times, exactly
discretised per call (``q += (1 − e^{−ω Δt}) (q_cmd(t − L) − q)``, the command linearly
interpolated). Used by the twin's `SimArm` (``servo``: the identified robot, ``--robot-params``),
by the UR emulator as injected truth, and fitted from the real arm's own log by the hardware bridge.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.errors import UsageError

FloatArray = np.ndarray


@dataclass(frozen=True)
class ServoParams:
    """Latency (s) and per-joint first-order servo bandwidth (Hz); ``bandwidth_hz`` None: ideal."""

    latency_s: float = 0.0
    bandwidth_hz: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if not 0.0 <= self.latency_s <= 0.5:
            raise UsageError(f"latency_s must be in [0, 0.5] s, got {self.latency_s!r}")
        if self.bandwidth_hz is not None and (len(self.bandwidth_hz) != 6
                                              or not all(0.1 <= f <= 200.0 for f in self.bandwidth_hz)):
            raise UsageError(f"bandwidth_hz must be 6 values in [0.1, 200] Hz, got {self.bandwidth_hz!r}")


class ServoFilter:
    """The servo model on a command stream: ``filter(t, q_cmd)`` -> the joints' target at ``t``."""

    def __init__(self, params: ServoParams, q0: FloatArray) -> None:
        self.params = params
        self.q = np.array(q0, dtype=np.float64)
        self._hist: list[tuple[float, FloatArray]] = []
        self._t: float | None = None

    def __call__(self, t: float, q_cmd: FloatArray) -> FloatArray:
        p = self.params
        self._hist.append((t, np.array(q_cmd, dtype=np.float64)))
        t_cmd = t - p.latency_s
        while len(self._hist) > 2 and self._hist[1][0] <= t_cmd:
            self._hist.pop(0)
        (ta, qa), (tb, qb) = self._hist[0], self._hist[min(1, len(self._hist) - 1)]
        w = 0.0 if tb <= ta else min(max((t_cmd - ta) / (tb - ta), 0.0), 1.0)
        delayed = qa if t_cmd <= ta else (1 - w) * qa + w * qb
        if p.bandwidth_hz is None:
            self.q = delayed
        else:
            dt = 0.0 if self._t is None else max(t - self._t, 0.0)
            self.q = self.q + (1 - np.exp(-2 * np.pi * np.asarray(p.bandwidth_hz) * dt)) * (delayed - self.q)
        self._t = t
        return self.q.copy()


# The twin's own servo chain (MuJoCo position servos, kp 2000 / kv 400, wrists 500 / 100) seen
# through the same model: fitted by `python scripts/identify_emulated_episode.py` (its "nominal"
# stage: an emulated pyramid-0 episode with nothing injected, replayed by `clutternav replay`).
TWIN_NOMINAL = ServoParams(0.0006, (3.22, 3.22, 3.22, 4.04, 4.03, 4.04))


def residual(robot: ServoParams, twin: ServoParams = TWIN_NOMINAL) -> ServoParams:
    """What the twin must add in front of its own servos to behave like ``robot``: the latency
    difference and, per joint, the time-constant difference ``τ = 1/(2π f)`` (two first-order
    lags in series ≈ one with the summed time constants); where the robot is faster than the
    twin nothing is added (the 200 Hz cap)."""
    latency = max(robot.latency_s - twin.latency_s, 0.0)
    if robot.bandwidth_hz is None:
        return ServoParams(latency, None)
    twin_f = twin.bandwidth_hz or (200.0,) * 6
    tau = [max(1 / (2 * np.pi * fr) - 1 / (2 * np.pi * ft), 1 / (2 * np.pi * 200.0))
           for fr, ft in zip(robot.bandwidth_hz, twin_f, strict=True)]
    return ServoParams(round(latency, 6), tuple(round(float(1 / (2 * np.pi * t)), 4) for t in tau))

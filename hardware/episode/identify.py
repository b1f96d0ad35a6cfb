"""Identification of the arm's servo from its own log: command latency and per-joint bandwidth.

The log is ur_rtde's file recording (`RTDEReceiveInterface.startFileRecording`, CSV with a
header: ``timestamp`` in s, ``target_q_0..5`` and ``actual_q_0..5`` in rad). The model is the
one of `twin.robot.servo` (`ServoParams`), which the UR emulator injects and the twin's `SimArm` loads:

    q̇_a,j(t) = ω_j (q_t,j(t − L) − q_a,j(t)),   ω_j = 2π f_j,

discretised between samples as ``q_a[k+1] = q_a[k] + (1 − e^{−ω_j Δt_k}) (q_t(t_k + Δt_k/2 − L)
− q_a[k])``, the target linearly interpolated at the interval's middle. `fit` grids the latency ``L`` (``LATENCY_STEP``)
and, for each, fits every ``ω_j`` by golden-section search on the one-step (equation) error;
the ``L`` with the least total error wins (a coarse grid); within ``LATENCY_BRACKET`` of it latency
and bandwidths are refined on the replay (output) error, which timing jitter of the samples
does not bias the way it biases the one-step error. `simulate` replays the targets through a model
(``None``: the nominal twin, which tracks its target exactly) and `tracking_rms` reports the
error of that replay against the measured joints, per joint and per motion (a motion = a run
of samples whose target moves). Deterministic: same log, same result.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hardware.episode.gripper_speed import GripperSpeed
from twin.errors import DataError, UsageError
from twin.robot.interface import FloatArray
from twin.robot.servo import ServoParams
from twin.schema import Schema, dict_of, list_of, number, optional, read_bytes, read_json, text
from twin.viz.charts import log_scalar_table
from twin.viz.readback import RecordingContents

LATENCY_MAX, LATENCY_STEP = 0.2, 0.004  # s: the coarse grid of the one-step fit
LATENCY_BRACKET, LATENCY_TOL = 0.012, 0.0005  # s: the output-error refinement around it
BANDWIDTH_HZ = (0.1, 200.0)
OUTPUT_ITERS = 25  # golden-section steps of the output-error refinement
MIN_EXCITATION = 1e-3  # rad of target travel below which a joint's bandwidth is not identified


@dataclass(frozen=True)
class JointLog:
    t: FloatArray  # (K,) s, strictly increasing
    target: FloatArray  # (K, 6) rad
    actual: FloatArray  # (K, 6) rad


def read_rtde_csv(path: str | Path) -> JointLog:
    """Read a ur_rtde recording (`DataError` on bad input): UTF-8 text (ur_rtde writes ASCII), CSV
    fields within the csv module's limit (128 KiB), finite numbers, time that never runs
    backwards and has no gap (`check_time`); duplicate timestamps are dropped."""
    p = Path(path)
    if not p.exists():
        raise UsageError(f"log {p} does not exist")
    raw = read_bytes(p)
    try:
        rows = list(csv.reader(io.StringIO(raw.decode("utf-8"), newline="")))
    except UnicodeDecodeError as exc:
        raise DataError(f"log {p}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start}); ur_rtde "
                        "writes ASCII CSV") from None
    except csv.Error as exc:
        raise DataError(f"log {p}: not a CSV recording ({exc})") from None
    if not rows:
        raise DataError(f"log {p} is empty")
    head = [h.strip() for h in rows[0]]
    need = ["timestamp"] + [f"{k}_{j}" for k in ("target_q", "actual_q") for j in range(6)]
    missing = [n for n in need if n not in head]
    if missing:
        raise DataError(f"log {p} lacks column(s) {', '.join(missing)} (record timestamp, target_q, actual_q)")
    try:
        data = np.array([[float(r[head.index(n)]) for n in need] for r in rows[1:] if r], dtype=np.float64)
    except (ValueError, IndexError) as exc:
        raise DataError(f"log {p}: not a numeric ur_rtde recording ({str(exc)[:120]})") from None
    data = data.reshape(-1, len(need))
    if len(data) < 10:  # a header alone (the fuzz suite's find: an IndexError before)
        raise DataError(f"log {p}: needs at least 10 samples, got {len(data)}")
    bad = np.argwhere(~np.isfinite(data))
    if len(bad):
        (i, j), = bad[:1]
        raise DataError(f"log {p}: row {i + 2} column {need[j]} is {data[i, j]} (every value must be finite)")
    check_time(data[:, 0], f"log {p}")
    return joint_log(data, str(p))


MAX_GAP_S = 0.5  # s: ur_rtde records every controller cycle (2 ms at 500 Hz); a longer pause is a gap


def check_time(t: NDArray[np.float64], where: str) -> None:
    """Timestamps (s) of a recording that samples continuously: never decreasing (a row that goes
    back in time is refused, not sorted into place) and no step longer than `MAX_GAP_S` (the
    replay would interpolate the target across the gap); `DataError` naming the row."""
    dt = np.diff(t)
    back = np.flatnonzero(dt < 0)
    if len(back):
        k = int(back[0])
        raise DataError(f"{where}: timestamp goes back at row {k + 3} ({t[k]:.6g} s -> {t[k + 1]:.6g} s)")
    gap = np.flatnonzero(dt > MAX_GAP_S)
    if len(gap):
        k = int(gap[0])
        raise DataError(f"{where}: timestamps jump by {dt[k]:.6g} s at row {k + 3} (at most {MAX_GAP_S} s "
                        "between samples): replay one continuous recording")


def joint_log(data: NDArray[np.float64], source: str) -> JointLog:
    """A `JointLog` from rows ``[timestamp, target_q 0..5, actual_q 0..5]`` (s, rad): at least 10
    finite samples; duplicate timestamps dropped; time from the first sample."""
    data = np.asarray(data, dtype=np.float64).reshape(-1, 13)
    if len(data) < 10 or not np.all(np.isfinite(data)):
        raise DataError(f"log {source}: needs at least 10 finite samples, got {len(data)}")
    data = data[np.argsort(data[:, 0], kind="stable")]
    keep = np.concatenate([[True], np.diff(data[:, 0]) > 0])
    data = data[keep]
    return JointLog(data[:, 0] - data[0, 0], data[:, 1:7], data[:, 7:13])


CONTROLLER_TIME = "robot_time"  # the controller's own timestamp (s), the timeline of the stream in a .rrd
CONTROLLER_STREAM = "robot/controller"  # entities <this>/target_q/j0..5, <this>/actual_q/j0..5


JOINT_COLUMNS = [f"{k}/j{j}" for k in ("target_q", "actual_q") for j in range(6)]


def read_rrd_joints(contents: RecordingContents, path: str | Path) -> JointLog:
    """The controller stream a `clutternav run --rrd` recording (read from ``path``) holds."""
    table = contents.scalar_table(CONTROLLER_STREAM, JOINT_COLUMNS, CONTROLLER_TIME)
    if table is None:
        raise DataError(f"recording {path} holds no complete controller stream ({CONTROLLER_STREAM}/target_q, "
                         "actual_q): record it with `clutternav run --rrd` on a real or emulated arm (a dry run "
                         "has none)")
    t, values = table
    return joint_log(np.column_stack([t, values]), str(path))


def log_controller_stream(stream: Any, log_rows: NDArray[np.float64]) -> None:
    """Write a controller stream (rows ``[timestamp s, target_q 0..5, actual_q 0..5]``, e.g. ur_rtde's
    file recording) into an open Rerun recording on the ``robot_time`` timeline."""
    rows = np.asarray(log_rows, dtype=np.float64).reshape(-1, 13)
    log_scalar_table(stream, CONTROLLER_STREAM, JOINT_COLUMNS, CONTROLLER_TIME, rows[:, 0], rows[:, 1:])


def log_rows(log: JointLog) -> NDArray[np.float64]:
    """``[t, target_q 0..5, actual_q 0..5]`` rows of a `JointLog` (what `log_controller_stream` writes)."""
    return np.column_stack([log.t, log.target, log.actual])


def simulate(log: JointLog, params: ServoParams | None) -> FloatArray:
    """The joints the model predicts for the logged targets, from the first measured joints."""
    if params is None or params.bandwidth_hz is None:
        return _delayed(log, 0.0 if params is None else params.latency_s)
    cmd = _midpoints(log, params.latency_s)
    omega = 2 * np.pi * np.asarray(params.bandwidth_hz)
    q = np.empty_like(log.actual)
    q[0] = log.actual[0]
    for k, dt in enumerate(np.diff(log.t)):
        q[k + 1] = q[k] + (1 - np.exp(-omega * dt)) * (cmd[k] - q[k])
    return q


def tracking_rms(log: JointLog, predicted: FloatArray) -> dict[str, Any]:
    """RMS of measured − predicted joints (rad): per joint, overall, and per motion."""
    err = log.actual - predicted
    moving = np.any(np.abs(np.diff(log.target, axis=0)) > 1e-9, axis=1)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], moving.astype(int), [0]])))
    per_motion = [float(np.sqrt(np.mean(err[a:b + 1] ** 2))) for a, b in zip(edges[::2], edges[1::2], strict=True)]
    return {"joint_rms_rad": [float(v) for v in np.sqrt(np.mean(err ** 2, axis=0))],
            "rms_rad": float(np.sqrt(np.mean(err ** 2))), "per_motion_rms_rad": per_motion}


def fit(log: JointLog) -> ServoParams:
    """Least-squares latency and bandwidths (see the module docstring)."""
    dt = np.diff(log.t)
    travel = np.ptp(log.target, axis=0)
    da = np.diff(log.actual, axis=0)

    def at(L: float) -> tuple[float, float, list[float]]:
        u = _midpoints(log, L) - log.actual[:-1]
        cost, freqs = 0.0, []
        for j in range(6):
            if travel[j] < MIN_EXCITATION:
                freqs.append(BANDWIDTH_HZ[1])
                continue
            def one_step(f: float, j: int = j) -> float:
                return float(np.sum((da[:, j] - (1 - np.exp(-2 * np.pi * f * dt)) * u[:, j]) ** 2))

            f, c = _golden(one_step)
            freqs.append(f)
            cost += c / travel[j] ** 2
        return cost, L, freqs

    best = min((at(float(L)) for L in np.arange(0.0, LATENCY_MAX + 1e-12, LATENCY_STEP)), key=lambda r: r[0])
    excited = travel >= MIN_EXCITATION
    lo, hi = max(best[1] - LATENCY_BRACKET, 0.0), min(best[1] + LATENCY_BRACKET, LATENCY_MAX)
    seen: dict[float, tuple[float, float, FloatArray]] = {}

    def oe(L: float) -> float:
        seen[L] = _output_error(log, L, excited)
        return seen[L][0]

    g = (np.sqrt(5) - 1) / 2
    c, d = hi - g * (hi - lo), lo + g * (hi - lo)
    fc, fd = oe(c), oe(d)
    while hi - lo > LATENCY_TOL:  # golden section on the latency (the error is unimodal near it)
        if fc < fd:
            hi, d, fd = d, c, fc
            c = hi - g * (hi - lo)
            fc = oe(c)
        else:
            lo, c, fc = c, d, fd
            d = lo + g * (hi - lo)
            fd = oe(d)
    out = min(seen.values(), key=lambda r: r[0])
    freqs = np.where(excited, out[2], BANDWIDTH_HZ[1])
    return ServoParams(round(float(out[1]), 6), tuple(round(float(f), 4) for f in freqs))


def _output_error(log: JointLog, L: float, excited: NDArray[np.bool_]) -> tuple[float, float, FloatArray]:
    """At latency ``L``: the bandwidths minimising the replay (output) error of every joint —
    a golden-section search run for the six joints at once — and the total normalised error."""
    cmd, dt = _midpoints(log, L), np.diff(log.t)
    scale = np.maximum(np.ptp(log.target, axis=0), MIN_EXCITATION) ** 2

    def cost(f: FloatArray) -> FloatArray:
        alpha = 1 - np.exp(-2 * np.pi * f[None, :] * dt[:, None])
        q, err = log.actual[0].copy(), np.zeros(6)
        for k in range(len(dt)):
            q = q + alpha[k] * (cmd[k] - q)
            err += (q - log.actual[k + 1]) ** 2
        return err / scale

    a, b, g = np.full(6, np.log(BANDWIDTH_HZ[0])), np.full(6, np.log(BANDWIDTH_HZ[1])), (np.sqrt(5) - 1) / 2
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = cost(np.exp(c)), cost(np.exp(d))
    for _ in range(OUTPUT_ITERS):
        left = fc < fd
        b, a = np.where(left, d, b), np.where(left, a, c)
        c_new, d_new = b - g * (b - a), a + g * (b - a)
        c, d = np.where(left, c_new, d), np.where(left, c, d_new)
        fd, fc = np.where(left, fc, fd), np.where(left, fc, fd)
        fresh = cost(np.exp(np.where(left, c, d)))
        fc, fd = np.where(left, fresh, fc), np.where(left, fd, fresh)
    f = np.exp((a + b) / 2)
    return float(np.sum(cost(f)[excited])), L, f


def write_params(path: str | Path, params: ServoParams, report: dict[str, Any],
                 gripper: GripperSpeed | None = None) -> None:
    """The fitted parameters (``--robot-params``), JSON, written to a temporary file and renamed:
    latency_s, bandwidth_hz, the report and, when identified, the gripper's finger rate."""
    from twin.io import write_json

    data: dict[str, Any] = {"latency_s": params.latency_s, "bandwidth_hz": list(params.bandwidth_hz or ()),
                            "model": "first-order servo + latency", "report": report}
    if gripper is not None:
        data["gripper"] = gripper.to_json()
    write_json(path, data)


# A ``--robot-params`` file as `write_params` writes it (``gripper`` is `gripper_speed`'s to read).
PARAMS_SCHEMA = Schema("robot params", {
    "latency_s": number(0.0, 0.5), "bandwidth_hz": list_of(number(*BANDWIDTH_HZ), max_len=6), "model": text(),
    "report": dict_of(), "gripper": optional(dict_of()),
}, required=frozenset({"latency_s", "bandwidth_hz"}))


def load_params(path: str | Path) -> ServoParams:
    """Read a ``--robot-params`` file (`PARAMS_SCHEMA`; no bandwidths: an ideal servo with the
    latency); `DataError` naming the file and the field on anything else."""
    d = PARAMS_SCHEMA.read(read_json(Path(path)), f"robot params {path}")
    bandwidth = d["bandwidth_hz"]
    if len(bandwidth) not in (0, 6):
        raise DataError(f"robot params {path}: field 'bandwidth_hz' must hold 6 values (one per joint) or none, "
                        f"got {len(bandwidth)}")
    return ServoParams(d["latency_s"], tuple(bandwidth) or None)


def _delayed(log: JointLog, latency: float, t: FloatArray | None = None) -> FloatArray:
    ts = (log.t if t is None else t) - latency
    return np.stack([np.interp(ts, log.t, log.target[:, j]) for j in range(6)], axis=1)


def _midpoints(log: JointLog, latency: float) -> FloatArray:
    """The delayed target at the middle of each sample interval (K − 1, 6): the servo's input
    over the interval, to second order in Δt."""
    return _delayed(log, latency, 0.5 * (log.t[:-1] + log.t[1:]))


def _golden(fn: Callable[[float], float], lo: float = BANDWIDTH_HZ[0], hi: float = BANDWIDTH_HZ[1],
            iters: int = 50) -> tuple[float, float]:
    """Minimise ``fn(f)`` over log-spaced f in [lo, hi]; returns (f, cost)."""
    a, b, g = np.log(lo), np.log(hi), (np.sqrt(5) - 1) / 2
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = fn(np.exp(c)), fn(np.exp(d))
    for _ in range(iters):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = fn(np.exp(c))
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = fn(np.exp(d))
    f = float(np.exp((a + b) / 2))
    return f, float(fn(f))

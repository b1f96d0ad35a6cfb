"""The 3F's finger speed identified from its own status stream: position-count rate per speed byte.

Robotiq's scales give a fingertip speed of about 22 + 88 · s / 255 mm/s for the speed byte ``s``
(`FACTS.md`); how that maps to the *position byte* depends on the finger's stroke. The quantity
the twin needs is the rate at which a freely moving finger's position (gPOA, 0–255) follows its
request, so that is what is identified, affine in the speed byte as the device's scale is:

    rate(s) = r_0 + (r_255 − r_0) · s / 255          (position counts per second).

A `GripperSample` is one status poll (time s, requested position, requested speed, finger A's
position). A *segment* is a run of samples with the same request and speed in which the finger
moves; its rate is the least-squares slope of position over time on the samples strictly between
where it started and where it stopped (the first and the last poll of a move straddle its start and
end). `fit_speed` solves the affine model over the segments by least squares (two distinct speeds
at least); with one speed it scales the device's nominal affine shape. `Robotiq3F` keeps the
samples of every wait (``status_log``); the twin's gripper loads the result (``rate_per_s``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from twin.errors import DataError
from twin.schema import read_json
from twin.viz.charts import log_scalar_table
from twin.viz.readback import RecordingContents

NOMINAL_SHAPE = (22.0, 110.0)  # mm/s at speed 0 and 255 (Robotiq): the ratio r_0 / r_255 with one speed
MIN_SAMPLES = 4  # interior samples a segment needs for a slope


class GripperSample(NamedTuple):
    """One status poll; `Robotiq3F.status_log` holds them as plain tuples in this order."""

    t: float  # s (any monotonic clock)
    request: int  # rPRA, 0..255
    speed: int  # rSPA, 0..255
    position: int  # gPOA, 0..255


@dataclass(frozen=True)
class GripperSpeed:
    """Position-count rate (counts/s) of a freely moving finger at speed bytes 0 and 255."""

    rate_0: float
    rate_255: float

    def rate(self, speed: int | float) -> float:
        return self.rate_0 + (self.rate_255 - self.rate_0) * float(speed) / 255.0

    def to_json(self) -> dict[str, float]:
        return {"rate_0_counts_s": round(self.rate_0, 4), "rate_255_counts_s": round(self.rate_255, 4)}


def segment_rates(log: Sequence[tuple[float, int, int, int]]) -> list[tuple[int, float]]:
    """``(speed byte, counts/s)`` of every segment in which the finger moved freely."""
    samples = [GripperSample(*row) for row in log]
    out: list[tuple[int, float]] = []
    k = 0
    while k < len(samples):
        j = k
        while j + 1 < len(samples) and (samples[j + 1].request, samples[j + 1].speed) == \
                (samples[k].request, samples[k].speed):
            j += 1
        seg = samples[k:j + 1]
        k = j + 1
        pos = np.array([s.position for s in seg], dtype=float)
        t = np.array([s.t for s in seg], dtype=float)
        if len(seg) < MIN_SAMPLES + 2 or np.ptp(pos) < 10:
            continue
        lo, hi = pos[0], pos[-1]
        inner = (pos > min(lo, hi)) & (pos < max(lo, hi))  # strictly between start and stop
        if inner.sum() < MIN_SAMPLES:
            continue
        slope = float(np.polyfit(t[inner], pos[inner], 1)[0])
        out.append((seg[0].speed, abs(slope)))
    return out


def fit_speed(samples: Sequence[tuple[float, int, int, int]]) -> GripperSpeed:
    """The affine rate model from the moves in ``samples`` (see the module docstring)."""
    rates = segment_rates(samples)
    if not rates:
        raise DataError("the gripper log holds no free finger motion to fit a speed to "
                         f"(segments need {MIN_SAMPLES + 2}+ polls and 10+ counts of travel)")
    s = np.array([r[0] for r in rates], dtype=float) / 255.0
    v = np.array([r[1] for r in rates], dtype=float)
    if np.ptp(s) < 0.1:  # one speed: scale the device's nominal shape to it
        shape = NOMINAL_SHAPE[0] + (NOMINAL_SHAPE[1] - NOMINAL_SHAPE[0]) * s
        scale = float(np.sum(v * shape) / np.sum(shape * shape))
        return GripperSpeed(scale * NOMINAL_SHAPE[0], scale * NOMINAL_SHAPE[1])
    A = np.column_stack([1.0 - s, s])  # rate = r_0 (1 − s) + r_255 s
    (r0, r255), *_ = np.linalg.lstsq(A, v, rcond=None)
    return GripperSpeed(float(r0), float(r255))


def load_gripper_speed(path: str | Path) -> GripperSpeed | None:
    """The gripper's identified finger rate in a ``--robot-params`` file, or None when it has none."""
    try:
        g = read_json(Path(path)).get("gripper")
        if g is None:
            return None
        speed = GripperSpeed(float(g["rate_0_counts_s"]), float(g["rate_255_counts_s"]))
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise DataError(f"robot params {path}: gripper: {exc}") from None
    if not 0 < speed.rate_0 <= speed.rate_255 < 10_000:
        raise DataError(f"robot params {path}: gripper rates must satisfy 0 < rate_0 <= rate_255, got {speed}")
    return speed


GRIPPER_TIME = "gripper_time"  # the driver's monotonic clock (s) of the 3F's status polls in a .rrd
GRIPPER_STREAM = "robot/gripper"  # entities <this>/request, <this>/speed, <this>/position
GRIPPER_COLUMNS = ["request", "speed", "position"]


def log_gripper_stream(stream: Any, polls: Sequence[tuple[float, int, int, int]]) -> None:
    """The 3F's status polls (`Robotiq3F.status_log`) into an open recording on ``gripper_time``."""
    if not polls:
        return
    rows = np.asarray(polls, dtype=np.float64)
    log_scalar_table(stream, GRIPPER_STREAM, GRIPPER_COLUMNS, GRIPPER_TIME, rows[:, 0] - rows[0, 0], rows[:, 1:])


def read_rrd_gripper(contents: RecordingContents) -> list[tuple[float, int, int, int]]:
    """The 3F's status polls a `clutternav run --rrd` recording holds (empty when it has none)."""
    table = contents.scalar_table(GRIPPER_STREAM, GRIPPER_COLUMNS, GRIPPER_TIME)
    if table is None:
        return []
    t, v = table
    return [(float(ti), int(a), int(b), int(c)) for ti, (a, b, c) in zip(t, v, strict=True)]

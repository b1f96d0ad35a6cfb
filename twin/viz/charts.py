"""Scalars over time and per-object bar charts.

* `log_scalar`: one value at the stream's current time (e.g. ``sim_time``), for a
  time-series view (disturbance in m, reward, joint error in rad, ...);
* `log_bar_chart`: per-object scores (critic Q values, removability) as two bar charts that
  share the object index as abscissa: ``<path>/objects`` for every object but the target and
  ``<path>/target`` for the highlighted one, in its own colour. A `rrb.BarChartView` with
  ``origin=<path>`` draws both.
"""

from __future__ import annotations

import numpy as np
import rerun as rr
from numpy.typing import ArrayLike

from twin.errors import UsageError
from twin.viz.primitives import as_rgba


def log_scalar(stream: rr.RecordingStream, path: str, value: float) -> None:
    """Log one real number at ``path`` (NaN allowed: a gap in the series)."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise UsageError(f"log_scalar takes one real number, got {type(value).__name__}")
    stream.log(path, rr.Scalars(float(value)))


def log_bar_chart(
    stream: rr.RecordingStream,
    path: str,
    values: ArrayLike,
    highlight_index: int | None = None,
    *,
    color: ArrayLike = (120, 160, 200),
    highlight_color: ArrayLike = (230, 60, 40),
) -> None:
    """Log ``values`` (N,) as bars at x = 0..N-1, bar ``highlight_index`` marked (or none)."""
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 1 or v.size == 0:
        raise UsageError(f"bar chart values must be a non-empty 1-D array, got shape {v.shape}")
    if highlight_index is not None and not 0 <= int(highlight_index) < v.size:
        raise UsageError(f"highlight_index must be in 0..{v.size - 1} or None, got {highlight_index}")
    index = np.arange(v.size)
    others = index if highlight_index is None else index[index != int(highlight_index)]
    target = index[:0] if highlight_index is None else index[[int(highlight_index)]]
    for name, idx, c in (("objects", others, color), ("target", target, highlight_color)):
        stream.log(
            f"{path}/{name}",
            rr.BarChart(v[idx], abscissa=idx.astype(np.float64), color=as_rgba(c)),
        )

"""Scalars over time and per-object bar charts.

* `log_scalar`: one value at the stream's current time (e.g. ``sim_time``), for a
  time-series view (disturbance in m, reward, joint error in rad, ...);
* `log_bar_chart`: per-object scores (critic Q values, removability) as two bar charts that
  share the object index as abscissa: ``<path>/objects`` for every object but the target and
  ``<path>/target`` for the highlighted one, in its own colour. A `rrb.BarChartView` with
  ``origin=<path>`` draws both;
* `log_marked_bars`: the same with any number of marked bars, each series its own entity
  (``<path>/objects``, ``<path>/target``, ``<path>/chosen``, ...): the view's legend names them.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import rerun as rr
from numpy.typing import ArrayLike

from twin.errors import UsageError
from twin.viz.primitives import as_rgba


def log_scalar_table(stream: rr.RecordingStream, root: str, names: list[str], timeline: str,
                     t_s: ArrayLike, values: ArrayLike) -> None:
    """A table of time series in one go: column k of ``values`` (N, len(names)) at ``root/names[k]``,
    row i at ``t_s[i]`` seconds on the duration timeline ``timeline`` (`RecordingContents.scalar_table`
    reads it back)."""
    v = np.asarray(values, dtype=np.float64).reshape(-1, len(names))
    times = rr.TimeColumn(timeline, duration=np.asarray(t_s, dtype=np.float64).reshape(-1))
    for k, name in enumerate(names):
        stream.send_columns(f"{root}/{name}", indexes=[times], columns=rr.Scalars.columns(scalars=v[:, k]))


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
    log_marked_bars(stream, path, values, {"target": (highlight_index, highlight_color)}, color=color)


def log_marked_bars(
    stream: rr.RecordingStream,
    path: str,
    values: ArrayLike,
    marks: Mapping[str, tuple[int | None, ArrayLike]],
    *,
    color: ArrayLike = (120, 160, 200),
) -> None:
    """Log ``values`` (N,) as bars at x = 0..N-1: bar ``i`` of each ``marks[name] = (i, colour)``
    under ``<path>/<name>`` (the first mark naming a bar wins; ``i`` None: an empty series), the
    rest under ``<path>/objects``. NaN values are drawn as 0."""
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 1 or v.size == 0:
        raise UsageError(f"bar chart values must be a non-empty 1-D array, got shape {v.shape}")
    v = np.nan_to_num(v, nan=0.0, posinf=0.0, neginf=0.0)
    index = np.arange(v.size)
    rest = np.ones(v.size, bool)
    series: list[tuple[str, np.ndarray, ArrayLike]] = []
    for name, (i, c) in marks.items():
        if i is not None and not 0 <= int(i) < v.size:
            raise UsageError(f"highlight_index must be in 0..{v.size - 1} or None, got {i}")
        take = index[:0] if i is None or not rest[int(i)] else index[[int(i)]]
        rest[take] = False
        series.append((name, take, c))
    for name, idx, c in [("objects", index[rest], color), *series]:
        stream.log(f"{path}/{name}", rr.BarChart(v[idx], abscissa=idx.astype(np.float64), color=as_rgba(c)))

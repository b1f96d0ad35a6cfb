"""Viewer layouts: one 3-D view per root side by side (``real`` | ``twin``), a time-series
panel below, and optionally bar-chart views for per-object scores. Time panel on ``sim_time``."""

from __future__ import annotations

from collections.abc import Sequence

import rerun.blueprint as rrb

from twin.errors import UsageError
from twin.viz.mujoco_log import SIM_TIME, normalise_root


def side_by_side_blueprint(
    roots: Sequence[str],
    *,
    series_origin: str = "/",
    bar_charts: Sequence[str] = (),
) -> rrb.Blueprint:
    """Blueprint with a `rrb.Spatial3DView` per root (left to right, in the order given) above a
    `rrb.TimeSeriesView` of every scalar under ``series_origin`` and a `rrb.BarChartView` per
    entry of ``bar_charts`` (paths given to `log_bar_chart`)."""
    if isinstance(roots, str) or len(roots) == 0:
        raise UsageError(f"roots must be a non-empty list of entity roots, got {roots!r}")
    clean = [normalise_root(r) for r in roots]
    if len(set(clean)) != len(clean):
        raise UsageError(f"roots must be distinct, got {list(roots)!r}")
    views_3d = [rrb.Spatial3DView(origin=f"/{r}", name=r) for r in clean]
    bottom: list[rrb.View] = [rrb.TimeSeriesView(origin=series_origin, name="metrics")]
    bottom += [rrb.BarChartView(origin=p, name=p.strip("/")) for p in bar_charts]
    return rrb.Blueprint(
        rrb.Vertical(rrb.Horizontal(*views_3d), rrb.Horizontal(*bottom), row_shares=[3, 1]),
        rrb.TimePanel(timeline=SIM_TIME),
        collapse_panels=False,
    )

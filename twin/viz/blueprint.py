"""Viewer layouts sent with every recording the project writes (`recording_blueprint`).

Every layout opens on a large 3-D view framed on the work cell (`twin.viz.framing`: explicit
eye position and look target, the same in every view) with the time panel on ``sim_time``;
beside it the panels that matter for the command:

    scene     the 3-D view alone (the settled pile, true boxes, target in red)
    remove    3-D (motion, finger boxes, waypoints, TCP path)
    perceive  3-D (cloud, detections vs truth) | the depth image with its pinhole
    demo      3-D with the decision view (boxes coloured by S; Q and |G| one click away) above
              the bar charts |G|, Q, S | depth image, decision legend, metrics over time
    run       real | twin side by side, same eye | tracking errors, gripper, event log

`side_by_side_blueprint` is the general form of ``run``: one 3-D view per root.
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun.blueprint as rrb

from twin.errors import UsageError
from twin.viz.decision_log import CHART_PATHS, ROOT
from twin.viz.framing import cell_view
from twin.viz.geometry import normalise_root
from twin.viz.mujoco_log import SIM_TIME

KINDS = ("scene", "remove", "perceive", "demo", "run")
CAMERA_IMAGE = "/perception/camera/image"  # `log_depth` under perception/camera
CHART_NAMES = {"g": "influence |G| (Fig. 7)", "q": "removability Q (Fig. 8)", "s": "score S (Fig. 9)"}


def _panels(*main: rrb.Container | rrb.View) -> rrb.Blueprint:
    """Side panels folded away (the views get the room); the time panel as a slim bar on
    ``sim_time`` with play and scrub controls."""
    return rrb.Blueprint(
        *main,
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=SIM_TIME, state="collapsed"),
    )


def _hide_other_scores() -> dict[str, rrb.EntityBehavior]:
    """Of the three coloured box sets, show the S one; Q and |G| stay in the view, hidden."""
    return {f"/{ROOT}/boxes/{CHART_PATHS[k]}": rrb.EntityBehavior(visible=False) for k in ("q", "g")}


def decision_charts() -> list[rrb.View]:
    """Bar-chart views |G|, Q, S (objects blue, target red, chosen gold, as the decision legend
    says: the plot legend would print full entity paths over the bars)."""
    return [rrb.BarChartView(origin=f"/{ROOT}/charts/{CHART_PATHS[k]}", name=CHART_NAMES[k],
                             plot_legend=rrb.PlotLegend(visible=False)) for k in ("g", "q", "s")]


def recording_blueprint(kind: str) -> rrb.Blueprint:
    """The layout for recordings of command ``kind`` (one of `KINDS`, see the module docstring)."""
    if kind not in KINDS:
        raise UsageError(f"blueprint kind must be one of {', '.join(KINDS)}, got {kind!r}")
    if kind == "run":
        return side_by_side_blueprint(["real", "twin"], series_origin="/tracking")
    # The depth image back-projected into 3-D would carpet the table; the 2-D view shows it.
    cell = cell_view("/", "work cell", contents=["+ /**", f"- /{ROOT}/charts/**", f"- {CAMERA_IMAGE}/depth"],
                     overrides=_hide_other_scores() if kind == "demo" else None)
    if kind in ("scene", "remove"):
        return _panels(cell)
    camera = rrb.Spatial2DView(origin=CAMERA_IMAGE, name="overhead depth camera")
    if kind == "perceive":
        return _panels(rrb.Horizontal(cell, camera, column_shares=[3, 2]))
    left = rrb.Vertical(cell, rrb.Horizontal(*decision_charts()), row_shares=[3, 1])
    right = rrb.Vertical(
        camera,
        rrb.TextDocumentView(origin=f"/{ROOT}/legend", name="decision"),
        rrb.TimeSeriesView(origin="/metrics", name="disturbance (m), objects moved"),
        row_shares=[2, 3, 1.2],
    )
    return _panels(rrb.Horizontal(left, right, column_shares=[3, 1.4]))


def side_by_side_blueprint(
    roots: Sequence[str],
    *,
    series_origin: str = "/",
    bar_charts: Sequence[str] = (),
) -> rrb.Blueprint:
    """A 3-D view per root (left to right, in the order given, each framed on the work cell with
    the same eye) above a `rrb.TimeSeriesView` of every scalar under ``series_origin``, the
    gripper positions, the event log, and a `rrb.BarChartView` per entry of ``bar_charts``."""
    if isinstance(roots, str) or len(roots) == 0:
        raise UsageError(f"roots must be a non-empty list of entity roots, got {roots!r}")
    clean = [normalise_root(r) for r in roots]
    if len(set(clean)) != len(clean):
        raise UsageError(f"roots must be distinct, got {list(roots)!r}")
    views_3d = [cell_view(f"/{r}", r) for r in clean]
    bottom: list[rrb.View] = [
        rrb.TimeSeriesView(origin=series_origin, name=series_origin.strip("/") or "metrics"),
        rrb.TimeSeriesView(origin="/gripper", name="gripper position (0-255)"),
        rrb.TextLogView(origin="/events", name="events"),
    ]
    bottom += [rrb.BarChartView(origin=p, name=p.strip("/")) for p in bar_charts]
    return _panels(rrb.Vertical(rrb.Horizontal(*views_3d), rrb.Horizontal(*bottom), row_shares=[3, 1]))

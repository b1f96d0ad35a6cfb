"""Rerun logging for the twin and the hardware bridge: every run that moves a robot writes an
``.rrd`` through a `Recorder`. Logging watches the flow of an episode and never sits inside it:
functions here take a `rerun.RecordingStream` (never the global recording) and plain data.

    recorder.py    Recorder: temp file + atomic rename
    geometry.py    MuJoCo geom -> Rerun archetype, names -> entity paths
    mujoco_log.py  MujocoLogger: static geometry once, moved body poses on ``sim_time``
    primitives.py  log_boxes, log_points, log_path
    charts.py      log_scalar, log_bar_chart (target highlighted)
    depth.py       log_depth (pinhole + depth image)
    framing.py     the work cell (CELL) and the eye every 3-D view opens with
    blueprint.py   recording_blueprint(kind), side_by_side_blueprint
    decision.py    DecisionStep: per-object Q, G, S of one step (recording and figures)
    decision_log.py log_decision: the decision view (coloured boxes, marked bar charts, legend)
    figures.py     write_figures: the paper's Figs. 7-9 as PNG (matplotlib)
    readback.py    read_recording (tests, checks), decision steps and blueprint back from a .rrd
"""

from twin.viz.blueprint import KINDS, recording_blueprint, side_by_side_blueprint
from twin.viz.charts import log_bar_chart, log_marked_bars, log_scalar
from twin.viz.decision import DecisionStep
from twin.viz.decision_log import log_decision
from twin.viz.depth import log_depth
from twin.viz.framing import CELL, Cell, cell_view, eye_controls
from twin.viz.mujoco_log import SIM_TIME, MujocoLogger
from twin.viz.primitives import log_boxes, log_path, log_points
from twin.viz.readback import PoseSeries, RecordingContents, read_recording
from twin.viz.recorder import Recorder

__all__ = [
    "CELL",
    "KINDS",
    "SIM_TIME",
    "Cell",
    "DecisionStep",
    "MujocoLogger",
    "PoseSeries",
    "Recorder",
    "RecordingContents",
    "cell_view",
    "eye_controls",
    "log_bar_chart",
    "log_boxes",
    "log_decision",
    "log_depth",
    "log_marked_bars",
    "log_path",
    "log_points",
    "log_scalar",
    "read_recording",
    "recording_blueprint",
    "side_by_side_blueprint",
]

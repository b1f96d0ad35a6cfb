"""Rerun logging for the twin and the hardware bridge: every run that moves a robot writes an
``.rrd`` through a `Recorder`. Logging watches the flow of an episode and never sits inside it:
functions here take a `rerun.RecordingStream` (never the global recording) and plain data.

    recorder.py    Recorder: temp file + atomic rename
    geometry.py    MuJoCo geom -> Rerun archetype, names -> entity paths
    mujoco_log.py  MujocoLogger: static geometry once, moved body poses on ``sim_time``
    primitives.py  log_boxes, log_points, log_path
    charts.py      log_scalar, log_bar_chart (target highlighted)
    depth.py       log_depth (pinhole + depth image)
    blueprint.py   side_by_side_blueprint
    readback.py    read_recording (tests, checks)
"""

from twin.viz.blueprint import side_by_side_blueprint
from twin.viz.charts import log_bar_chart, log_scalar
from twin.viz.depth import log_depth
from twin.viz.mujoco_log import SIM_TIME, MujocoLogger
from twin.viz.primitives import log_boxes, log_path, log_points
from twin.viz.readback import PoseSeries, RecordingContents, read_recording
from twin.viz.recorder import Recorder

__all__ = [
    "SIM_TIME",
    "MujocoLogger",
    "PoseSeries",
    "Recorder",
    "RecordingContents",
    "log_bar_chart",
    "log_boxes",
    "log_depth",
    "log_path",
    "log_points",
    "log_scalar",
    "read_recording",
    "side_by_side_blueprint",
]

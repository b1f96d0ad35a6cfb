"""A dataset's episodes in Rerun: the overhead colour and depth frames, the joints, the gripper
and the commanded action over robot time, the removals as events.

Entities (per episode ``e``): ``dataset/episode_<e>/overhead/rgb`` (Image) and ``…/depth``
(DepthImage, metres = 1000 mm), ``…/state/<joint>`` and ``…/action/<joint>`` (Scalars),
``…/removal`` (TextLog: object and outcome at the frame of the decision), on the duration
timeline ``robot_time`` (frame k of an episode at k / fps s).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from twin.dataset.frames import STATE_NAMES
from twin.viz.recorder import Recorder

TIMELINE = "robot_time"


def write_rrd(episodes: list[Any], path: Path, fps: int) -> Path:
    """Write ``episodes`` into the recording ``path`` (atomically, `twin.viz.recorder.Recorder`)."""
    import rerun as rr

    with Recorder(path, application_id="clutternav_dataset") as rec:
        s = rec.stream
        for i, e in enumerate(episodes):
            root = f"dataset/episode_{i}"
            by_frame = {r.frame: r for r in e.removals}
            for k in range(len(e.frames)):
                s.set_time(TIMELINE, duration=k / fps)
                s.log(f"{root}/overhead/rgb", rr.Image(e.frames.rgb[k]))
                s.log(f"{root}/overhead/depth", rr.DepthImage(e.frames.depth_mm[k], meter=1000.0))
                for j, name in enumerate(STATE_NAMES):
                    s.log(f"{root}/state/{name}", rr.Scalars(float(e.frames.state[k, j])))
                    s.log(f"{root}/action/{name}", rr.Scalars(float(e.frames.action[k, j])))
                if k in by_frame:
                    r = by_frame[k]
                    s.log(f"{root}/removal", rr.TextLog(f"remove {r.object}: {r.reason}, O_d {r.moved}, D_total "
                                                        f"{r.disturbance_m * 100:.1f} cm"))
    return path

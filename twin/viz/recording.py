"""Rerun recordings of twin runs: the scene's bodies on the ``sim_time`` timeline.

`SceneRecording` attaches a `twin.viz.MujocoLogger` to a `Scene` as a controller that logs the
moved bodies every ``period`` seconds of simulated time (25 Hz by default), so every motion the
twin makes — arm, gripper, falling boxes — ends up in the recording without the motion code
knowing about Rerun.

Every recording carries the layout of its command (``kind``, `twin.viz.blueprint.KINDS`:
``scene``, ``remove``, ``perceive``, ``demo``) framed on the work cell, and objects are drawn only
while inside the cell (`twin.viz.framing.CELL`): a removed object is cleared, not parked far away.
"""

from __future__ import annotations

import os
from types import TracebackType

import rerun as rr

from twin import truth
from twin.sim.scene import Scene
from twin.viz import CELL, MujocoLogger, Recorder, log_boxes, recording_blueprint


class SceneRecording:
    """Context manager: ``with SceneRecording(scene, "run.rrd", kind="remove") as rec: ...``;
    ``period`` in s of sim time."""

    def __init__(self, scene: Scene, path: str | os.PathLike[str], root: str = "twin", period: float = 0.04,
                 kind: str = "scene") -> None:
        self.scene, self.period = scene, period
        self.recorder = Recorder(path, blueprint=recording_blueprint(kind))
        self.root = root
        self._last = -1e9
        self.logger: MujocoLogger | None = None

    @property
    def stream(self) -> rr.RecordingStream:
        return self.recorder.stream

    def __enter__(self) -> SceneRecording:
        self.recorder.open()
        self.logger = MujocoLogger(self.recorder.stream, self.scene.model, root=self.root, cell=CELL)
        self.log_now()
        self.scene.controllers.append(self._tick)
        return self

    def set_time(self) -> None:
        self.stream.set_time("sim_time", duration=self.scene.time)

    def log_now(self) -> None:
        assert self.logger is not None
        self.logger.log_state(self.scene.data, time_s=self.scene.time)
        self._last = self.scene.time

    def _tick(self, t: float) -> None:
        if t - self._last >= self.period:
            self.log_now()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._tick in self.scene.controllers:
            self.scene.controllers.remove(self._tick)
        if exc_type is None:
            self.log_now()
            self.recorder.close()
        else:
            self.recorder.abort()


def record_scene(scene: Scene, path: str | os.PathLike[str], target: str | None = None) -> None:
    """A recording of the scene as it is now (geometry, poses, true boxes, target marked)."""
    with SceneRecording(scene, path, kind="scene") as rec:
        rec.set_time()
        with truth.scoring():  # drawn: display, not the robot side
            boxes = scene.true_boxes()
        log_boxes(rec.stream, "twin/truth/boxes", [b for b in boxes if b.name != target], color=(90, 200, 90))
        if target is not None:
            log_boxes(rec.stream, "twin/truth/target", [b for b in boxes if b.name == target], color=(230, 40, 40))

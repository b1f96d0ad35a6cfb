"""What the run process knows about the cell: a camera, and (emulated cell only) the twin's truth.

* `TwinWorld`: the emulator's world-state service (`hardware.emulate.twin_state`) — true boxes, object
  names, the target, whether the pile is at rest, and depth frames of the twin's camera.
* `CameraWorld`: a depth camera only (`hardware.drivers.realsense.RealSenseSource`): no truth; its
  detections keep identities across observations (`hardware.episode.identity`, names ``obj_<id>``), so
  disturbance is measured per physical object on perceived centroids.

`observe` turns either into the `twin.rl.observe.Observation` the policy reads with the builders
`twin.rl.observe.Observer` uses in-process: ``truth`` slots are the scenario's objects in scene
order; ``perception`` slots are the detections of `twin.perception.perceive` on the depth frame
(linked to the nearest true object within ``match_gate`` when the truth is known).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np

from hardware.emulate.twin_state import TwinStateClient
from hardware.episode.identity import Tracks, Update
from hardware.episode.identity import update as identity_update
from twin.errors import UsageError
from twin.geometry.box import Box
from twin.perception.camera import CameraModel
from twin.perception.self_filter import KinematicSelfFilter
from twin.rl.features import N_MAX
from twin.rl.observe import Observation, link_to_truth, perceived_observation, truth_observation

DepthSource = Callable[[], tuple[np.ndarray, CameraModel]]


class Frame(NamedTuple):
    """One observed depth frame as it was used: the image (m), its camera, and the robot
    self-filter mask function it was observed with (None: no robot joints were given)."""

    depth: np.ndarray
    camera: CameraModel
    exclude: Callable[[np.ndarray], np.ndarray] | None


@dataclass
class TwinWorld:
    client: TwinStateClient
    names: list[str] = field(default_factory=list)
    target: str | None = None
    time_scale: float = 1.0

    def __post_init__(self) -> None:
        info = self.client.info()
        self.names, self.target = list(info["objects"]), str(info["target"])
        self.time_scale = float(info["realtime_factor"])
        self.scenario, self.seed = str(info["scenario"]), int(info["seed"])

    def truth(self) -> tuple[dict[str, Box], set[str], bool]:
        boxes, removed, at_rest = self.client.boxes()
        return {b.name: b for b in boxes}, removed, at_rest

    def depth(self) -> tuple[np.ndarray, CameraModel]:
        return self.client.depth()

    def pos(self, name: str) -> np.ndarray:
        return self.client.pos(name)

    def wait_settled(self, name: str, success: bool, settle_s: float) -> bool:
        """Poll until the pile is at rest (and a picked object has left the cell), at most
        ``settle_s`` of sim time (after a minimum of 0.3 s)."""
        scale = max(self.time_scale, 1e-3)
        t_end = time.perf_counter() + settle_s / scale
        time.sleep(0.3 / scale)
        while True:
            _, removed, at_rest = self.truth()
            if at_rest and (not success or name in removed):
                return True
            if time.perf_counter() >= t_end:
                return False
            time.sleep(0.05)


@dataclass
class CameraWorld:
    source: DepthSource
    colour: Callable[[], np.ndarray] | None = None  # RGB aligned to the last depth (target by colour)
    names: list[str] = field(default_factory=list)
    target: str | None = None
    time_scale: float = 1.0
    settle_wait_s: float = 1.0  # s of wall time to give the pile after a removal (nothing to poll)
    last_frame: Frame | None = None  # the last observation's frame (the bin check reads it after a release)
    tracks: Tracks = field(default_factory=Tracks.empty)
    last_update: Update | None = None
    expected_gone: set[int] = field(default_factory=set)

    def truth(self) -> tuple[dict[str, Box], set[str], bool]:
        raise UsageError("no ground truth on a real cell; use --source perception")

    def depth(self) -> tuple[np.ndarray, CameraModel]:
        return self.source()

    def wait_settled(self, name: str, success: bool, settle_s: float) -> bool:
        time.sleep(min(settle_s, self.settle_wait_s))
        return False

    def identify(self, dets: list[Box], gate: float) -> list[str | None]:
        """Stable names ``obj_<id>`` for this observation's detections (`hardware.episode.identity`);
        the ids in ``expected_gone`` (the object just removed) are expected to vanish."""
        pos = np.array([d.pos for d in dets]).reshape(-1, 3)
        size = np.array([d.size for d in dets]).reshape(-1, 3)
        upd = identity_update(self.tracks, pos, size, self.expected_gone, gate=gate)
        self.tracks, self.last_update, self.expected_gone = upd.tracks, upd, set()
        return [f"obj_{int(i)}" for i in upd.ids]


def observe(world: World, source: str, n_max: int = N_MAX, match_gate: float = 0.05,
            stride: int = 2, robot_q: np.ndarray | None = None) -> tuple[Observation, np.ndarray | None]:
    """The observation and, for ``perception``, the segmented cloud (above the table, base frame,
    m), built by the twin's own builders (`twin.rl.observe`). ``robot_q``: the arm's measured
    joints (rad); with them the arm's and gripper's own points are dropped first (the twin's
    self-filter on a kinematic copy, `twin.perception.self_filter.KinematicSelfFilter`)."""
    if source == "truth":
        boxes_by_name, removed, _ = world.truth()
        return truth_observation(world.names, boxes_by_name, removed, world.target, n_max), None
    from twin.perception import PerceptionParams, perceive

    depth, cam = world.depth()
    exclude = _self_filter().exclude(robot_q) if robot_q is not None else None
    result = perceive(depth, cam, PerceptionParams(stride=stride), exclude=exclude)
    dets: list[Box] = list(result.boxes)[:n_max]
    if isinstance(world, CameraWorld):  # a real cell: identities tracked across observations
        det_names: list[str | None] = world.identify(dets, match_gate)
        dets = [replace(d, name=str(n)) for d, n in zip(dets, det_names, strict=True)]
    else:  # the emulated cell: linked to the twin's truth, for scoring only
        truth, removed, _ = world.truth()
        present = [n for n in world.names if n not in removed and n in truth]
        det_names = link_to_truth(dets, present, np.array([truth[n].pos for n in present]), match_gate)
    # The target by colour (twin.perception.target), never from the truth: a world that gives
    # a colour frame aligned to its depth (``colour()``) finds it; one that does not has none.
    t_slot: int | None = None
    colour = getattr(world, "colour", None)
    if colour is not None:
        from twin.perception.target import find_target

        t_slot, _ = find_target(colour(), result)
    obs = perceived_observation(dets, det_names, t_slot, result.points, n_max)
    if isinstance(world, CameraWorld):  # kept as it is: only a check after a release deprojects it
        world.last_frame = Frame(depth, cam, exclude)
    return obs, obs.extras["cloud"]  # type: ignore[return-value]


@functools.cache
def _self_filter() -> KinematicSelfFilter:
    """One kinematic copy of the arm per process (built on first use: ~0.2 s)."""
    return KinematicSelfFilter()


@dataclass
class LocalWorld:
    """A twin scene in this process as the world (``--dry-run``: the twin's own prediction)."""

    rig: object
    names: list[str] = field(default_factory=list)
    target: str | None = None
    time_scale: float = 1.0

    def __post_init__(self) -> None:
        sc = self.rig.scenario  # type: ignore[attr-defined]
        self.names, self.target = list(sc.scene.object_names), sc.target
        self.scenario, self.seed = sc.name, sc.seed
        self._renderer: object | None = None

    def truth(self) -> tuple[dict[str, Box], set[str], bool]:
        scene = self.rig.scene  # type: ignore[attr-defined]
        return {b.name: b for b in scene.true_boxes()}, set(scene.removed), scene.at_rest()

    def depth(self) -> tuple[np.ndarray, CameraModel]:
        from twin.perception.camera import render

        scene = self.rig.scene  # type: ignore[attr-defined]
        cam = CameraModel.from_mujoco(scene.model, scene.data, "overhead")
        frame = render(self._renderer_for(cam), scene.data, cam)
        return frame.depth, cam

    def _renderer_for(self, cam: CameraModel) -> Any:
        import mujoco

        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.rig.scene.model, cam.height, cam.width)  # type: ignore[attr-defined]
        return self._renderer

    def colour(self) -> np.ndarray:
        """RGB (H, W, 3) uint8 of the same camera, aligned to `depth` (same pinhole): the
        target is found in it by colour."""
        from twin.perception.camera import render

        scene = self.rig.scene  # type: ignore[attr-defined]
        cam = CameraModel.from_mujoco(scene.model, scene.data, "overhead")
        frame = render(self._renderer_for(cam), scene.data, cam, rgb=True)
        assert frame.rgb is not None
        return frame.rgb

    def pos(self, name: str) -> np.ndarray:
        return self.rig.scene.pos(name)  # type: ignore[attr-defined, no-any-return]

    def wait_settled(self, name: str, success: bool, settle_s: float) -> bool:
        """As `twin.skill.removal.remove_physical`: a picked object leaves the cell, the pile settles."""
        from twin.skill.removal import KEEP_AWAKE_S

        scene = self.rig.scene  # type: ignore[attr-defined]
        if success and name in scene.present:
            scene.delete(name)
        settled, _ = scene.settle(max_time=settle_s, keep_awake_s=KEEP_AWAKE_S)
        return bool(settled)


World = TwinWorld | CameraWorld | LocalWorld

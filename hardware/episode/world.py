"""The two hardware worlds of `twin.rl.world.World`: the emulated cell and the camera cell.

* `EmulatedWorld`: the twin served as hardware, seen through its world-state service
  (`hardware.emulate.twin_state`) — true boxes, object names, the target, whether the pile is at
  rest, and depth frames of the twin's overhead camera. Its truth scores (positions, the removal
  confirmed by the object leaving the cell into the bin) and, in truth mode only, is what the
  robot observes and tracks a lift on.
* `CameraWorld`: a real cell, a depth camera only (`hardware.drivers.realsense.RealSenseSource`)
  and its calibration: no truth. Detections keep identities across observations
  (`hardware.episode.identity`, names ``obj_<id>``), so disturbance is measured per physical
  object on perceived centroids, and a removal is confirmed by the camera: the object gone from
  the pile region (and, with the bin in view, seen arriving there: `hardware.episode.bin_check`).

Both observe with the twin's own builders (`twin.rl.observe`): ``truth`` slots are the scenario's
objects in scene order; ``perception`` slots are the detections of `twin.perception.perceive` on
the depth frame, the robot's own points dropped first by the twin's self-filter posed at the
measured joints (``robot_q``), the target found by colour when the world gives a colour frame.
The in-process twin (`twin.rl.world.SimWorld`) is the third world (``clutternav run --dry-run``).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np

from hardware.emulate.twin_state import TwinStateClient
from hardware.episode.bin_check import BinRegion
from hardware.episode.identity import Tracks, Update, pile_region, removal_confirmed
from hardware.episode.identity import update as identity_update
from twin import truth
from twin.errors import UsageError
from twin.geometry.box import Box
from twin.perception.camera import CameraModel
from twin.perception.self_filter import KinematicSelfFilter
from twin.rl.features import N_MAX
from twin.rl.observe import SOURCES, Observation, link_to_truth, perceived_observation, truth_observation
from twin.skill.cell import Confirmed

DepthSource = Callable[[], tuple[np.ndarray, CameraModel]]


class Frame(NamedTuple):
    """One observed depth frame as it was used: the image (m), its camera, and the robot
    self-filter mask function it was observed with (None: no robot joints were given)."""

    depth: np.ndarray
    camera: CameraModel
    exclude: Callable[[np.ndarray], np.ndarray] | None


@functools.cache
def _self_filter() -> KinematicSelfFilter:
    """One kinematic copy of the arm per process (built on first use: ~0.2 s)."""
    return KinematicSelfFilter()


@dataclass
class HardwareWorld:
    """What both hardware worlds share: the source, the perception settings, the arm's joints
    (``robot_q``, for the self-filter), the object names, target, time scale and scenario."""

    source: str = "perception"
    robot_q: Callable[[], np.ndarray] | None = None
    n_max: int = N_MAX
    match_gate: float = 0.05  # m
    stride: int = 2
    names: list[str] = field(default_factory=list)
    target: str | None = None
    time_scale: float = 1.0  # robot seconds per wall second
    scenario_name: str = "real"
    scenario_seed: int = 0
    last_frame: Frame | None = None  # the last perception frame
    plans_on_truth = False  # the arm always plans around the boxes the policy saw

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise UsageError(f"unknown source {self.source!r}; allowed: {', '.join(SOURCES)}")

    def time(self) -> float:
        """Robot time (s): wall time scaled by the cell's real-time factor."""
        return time.perf_counter() * self.time_scale

    def _perceive(self) -> tuple[list[Box], Any, Frame]:
        from twin.perception import PerceptionParams, perceive

        depth, cam = self._depth()
        exclude = _self_filter().exclude(self.robot_q()) if self.robot_q is not None else None
        result = perceive(depth, cam, PerceptionParams(stride=self.stride), exclude=exclude)
        self.last_frame = Frame(depth, cam, exclude)
        return list(result.boxes)[: self.n_max], result, self.last_frame

    def _depth(self) -> tuple[np.ndarray, CameraModel]:
        raise NotImplementedError

    def _target_slot(self, result: Any) -> int | None:
        """The target by colour (`twin.perception.target`), never from the truth: a world with a
        colour frame aligned to its depth finds it; one without has none."""
        colour = getattr(self, "colour", None)
        if colour is None:
            return None
        from twin.perception.target import find_target

        return find_target(colour(), result)[0]


@dataclass
class EmulatedWorld(HardwareWorld):
    """The emulated cell (see the module docstring)."""

    client: TwinStateClient | None = None
    measured = "true centroids from the twin"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.client is None:
            raise UsageError("the emulated cell needs its world-state client")
        info = self.client.info()
        self.names, self.target = list(info["objects"]), str(info["target"])
        self.time_scale = float(info["realtime_factor"])
        self.scenario_name, self.scenario_seed = str(info["scenario"]), int(info["seed"])
        self.truth_holders: tuple[object, ...] = (self.client,)

    @property
    def _client(self) -> TwinStateClient:
        assert self.client is not None
        return self.client

    def _depth(self) -> tuple[np.ndarray, CameraModel]:
        return self._client.depth()

    def truth(self) -> dict[str, Box] | None:
        with truth.scoring():
            boxes, removed, _ = self._client.boxes()
        return {b.name: b for b in boxes if b.name not in removed}

    def observe(self) -> Observation:
        if self.source == "truth":
            boxes, removed, _ = self._client.boxes()
            return truth_observation(self.names, {b.name: b for b in boxes}, removed, self.target, self.n_max)
        dets, result, _ = self._perceive()
        with truth.scoring():  # the link to the true objects is for scoring only
            now = self.truth() or {}
            present = [n for n in self.names if n in now]
            names = link_to_truth(dets, present, np.array([now[n].pos for n in present]), self.match_gate)
        return perceived_observation(dets, names, self._target_slot(result), result.points, self.n_max)

    def positions(self, gone: str | None = None) -> dict[str, np.ndarray]:
        return {n: b.pos for n, b in (self.truth() or {}).items()}

    def lift_track(self, name: str | None) -> Callable[[], np.ndarray] | None:
        if self.source != "truth" or name is None:
            return None
        return lambda: self._client.pos(name)

    def _removed_of(self, name: str | None, before: dict[str, np.ndarray]) -> list[str]:
        candidates = [name] if self.source == "truth" else [*([name] if name else []), *before]
        with truth.scoring():
            _, removed, _ = self._client.boxes()
        return [n for n in candidates if n in removed]

    def wait_settled(self, name: str | None, success: bool, settle_s: float, before: dict[str, np.ndarray]) -> bool:
        """Poll until the pile is at rest (and a picked object has left the cell into the bin),
        at most ``settle_s`` of robot time (after a minimum of 0.3 s)."""
        scale = max(self.time_scale, 1e-3)
        t_end = time.perf_counter() + settle_s / scale
        time.sleep(0.3 / scale)
        while True:
            with truth.scoring():
                _, _, at_rest = self._client.boxes()
            if at_rest and (not success or self._removed_of(name, before)):
                return True
            if time.perf_counter() >= t_end:
                return False
            time.sleep(0.05)

    def confirm_removal(self, name: str | None, box: Box, success: bool, before: dict[str, np.ndarray],
                        after: dict[str, np.ndarray]) -> Confirmed:
        taken = tuple(self._removed_of(name, before)) if success else ()
        if success and not taken:
            return Confirmed(False, "dropped", "the object did not leave the cell into the bin")
        return Confirmed(success, taken=taken)

    def target_removed(self) -> bool:
        with truth.scoring():
            return self.target in self._client.boxes()[1]


@dataclass
class CameraWorld(HardwareWorld):
    """A real cell seen by a calibrated depth camera (see the module docstring).

    ``depth`` returns a frame and its camera model; ``calibration`` is ``T_base_cam`` (4×4, m),
    which replaces the frame's extrinsics; ``colour`` an RGB frame aligned to the last depth;
    ``bin`` the bin's region for the arrival check (None: not checked)."""

    depth: DepthSource | None = None
    calibration: np.ndarray | None = None
    colour: Callable[[], np.ndarray] | None = None
    bin: BinRegion | None = None
    settle_wait_s: float = 1.0  # s of wall time to give the pile after a removal (nothing to poll)
    tracks: Tracks = field(default_factory=Tracks.empty)
    last_update: Update | None = None
    expected_gone: set[int] = field(default_factory=set)
    frame_before: Frame | None = None  # the frame of the observation before the pick (the bin check)
    measured = "perceived centroids"
    truth_holders: tuple[object, ...] = ()

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.source != "perception":
            raise UsageError("a real cell has no ground truth; allowed source: perception")
        if self.depth is None:
            raise UsageError("source perception needs a depth camera, and this cell has none")
        if self.calibration is None:
            raise UsageError("a real cell needs its camera calibration (camera-to-base transform: --calibration FILE)")
        from hardware.drivers.calibration import validate_transform

        self.calibration = validate_transform(self.calibration)

    def _depth(self) -> tuple[np.ndarray, CameraModel]:
        assert self.depth is not None and self.calibration is not None
        depth, cam = self.depth()
        return depth, replace(cam, T_base_cam=self.calibration)

    def truth(self) -> dict[str, Box] | None:
        return None

    def observe(self, expect_gone: str | None = None) -> Observation:
        """Detections named by their tracked identity; ``expect_gone`` names the object just
        removed (its track is expected to vanish)."""
        if expect_gone is not None and expect_gone.startswith("obj_"):
            self.expected_gone = {int(expect_gone[4:])}
        dets, result, _ = self._perceive()
        names: list[str | None] = list(self.identify(dets))
        dets = [replace(d, name=str(n)) for d, n in zip(dets, names, strict=True)]
        return perceived_observation(dets, names, self._target_slot(result), result.points, self.n_max)

    def identify(self, dets: list[Box]) -> list[str]:
        """Stable names ``obj_<id>`` for this observation's detections (`hardware.episode.identity`);
        the ids in ``expected_gone`` (the object just removed) are expected to vanish."""
        pos = np.array([d.pos for d in dets]).reshape(-1, 3)
        size = np.array([d.size for d in dets]).reshape(-1, 3)
        upd = identity_update(self.tracks, pos, size, self.expected_gone, gate=self.match_gate)
        self.tracks, self.last_update, self.expected_gone = upd.tracks, upd, set()
        return [f"obj_{int(i)}" for i in upd.ids]

    def positions(self, gone: str | None = None) -> dict[str, np.ndarray]:
        """One observation: tracked name -> perceived centroid (base frame, m); ``gone``: the
        object just removed. Without ``gone`` this is the observation before a pick, whose
        frame the bin check compares with (`frame_before`)."""
        obs = self.observe(expect_gone=gone)
        if gone is None:
            self.frame_before = self.last_frame
        return {n: b.pos for n, b in zip(obs.names, obs.boxes, strict=True) if n is not None and b is not None}

    def lift_track(self, name: str | None) -> Callable[[], np.ndarray] | None:
        return None

    def wait_settled(self, name: str | None, success: bool, settle_s: float, before: dict[str, np.ndarray]) -> bool:
        time.sleep(min(settle_s, self.settle_wait_s))
        return False

    def confirm_removal(self, name: str | None, box: Box, success: bool, before: dict[str, np.ndarray],
                        after: dict[str, np.ndarray]) -> Confirmed:
        """A success counts once the picked object is no longer seen in the pile region (the xy
        bounds of the pile before the pick, 5 cm margin: neither tracked there nor reappeared
        there) and, with the bin in view, something was seen arriving in the bin."""
        upd = self.last_update
        ident = {} if upd is None else {"identity": {"appeared": [f"obj_{i}" for i in upd.appeared],
                                                     "vanished_unexpectedly": [f"obj_{i}" for i in upd.unexpected]}}
        if not success:
            return Confirmed(False, extra=ident)
        if not self.gone_from_pile(str(name), before, box.pos, after):
            return Confirmed(False, "dropped", "the camera still sees it on the pile", extra=ident)
        if not self.seen_in_bin(self.frame_before):
            return Confirmed(False, "dropped", "the camera did not see it arrive in the bin", extra=ident)
        return Confirmed(True, taken=(str(name),), extra=ident)

    def gone_from_pile(self, name: str, before: dict[str, np.ndarray], picked: np.ndarray,
                       after: dict[str, np.ndarray]) -> bool:
        upd = self.last_update
        if upd is None or not name.startswith("obj_"):
            return True
        region = pile_region(np.array([*before.values(), picked]).reshape(-1, 3))
        pos = np.array([after[f"obj_{int(i)}"] for i in upd.ids]).reshape(-1, 3)
        return removal_confirmed(int(name[4:]), upd, pos, region)

    def seen_in_bin(self, before: Frame | None) -> bool:
        """The last observation shows something arriving in the bin since the frame ``before``;
        True when there is nothing to check (no bin given, no earlier frame, or the bin out of view)."""
        after, region = self.last_frame, self.bin
        if region is None or before is None or after is None or not region.in_view(after.camera):
            return True
        return region.seen_arriving(region.points(*before), region.points(*after))

    def target_removed(self) -> bool:
        return False  # the target is unknown on a real cell

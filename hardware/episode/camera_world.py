"""`CameraWorld`: a real cell seen by a calibrated depth camera, no truth (see
`hardware.episode.world`)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from hardware.episode.bin_check import BinRegion
from hardware.episode.cell_world import DepthSource, Frame, HardwareWorld
from hardware.episode.identity import Tracks, Update, pile_region, removal_confirmed
from hardware.episode.identity import update as identity_update
from twin.errors import UsageError
from twin.geometry.box import Box
from twin.perception.camera import CameraModel
from twin.rl.observe import Observation, perceived_observation
from twin.skill.cell import Confirmed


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
    cell_kind = "real"  # a dataset's ``source``: a camera cell's features and outcomes are the real camera's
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

"""`EmulatedWorld`: the twin served as hardware, seen through its world-state service (see
`hardware.episode.world`)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hardware.emulate.twin_state import TwinStateClient
from hardware.episode.cell_world import HardwareWorld
from twin import truth
from twin.errors import UsageError
from twin.geometry.box import Box
from twin.perception.camera import CameraModel
from twin.rl.observe import Observation, link_to_truth, perceived_observation, truth_observation
from twin.skill.cell import Confirmed


@dataclass
class EmulatedWorld(HardwareWorld):
    """The emulated cell (see the module docstring)."""

    client: TwinStateClient | None = None
    measured = "true centroids from the twin"
    cell_kind = "emulated"  # a dataset's ``source``: only the emulator serves a world state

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

    def camera_images(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The emulated camera's depth of the last observation (perception mode: the frame it
        perceived; truth mode, which reads no camera: one frame of the camera now, right after
        the observation). The emulator's camera has no colour stream."""
        if self.source == "perception" and self.last_frame is not None:
            return self.last_frame.depth, None
        return self._depth()[0], None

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



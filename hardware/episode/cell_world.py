"""What the two hardware worlds share (`hardware.episode.world`): the source, the perception
settings, the arm's measured joints for the self-filter, names, target, time scale, and one
perception pass of a depth frame with the robot's own points dropped first (the twin's
self-filter on a kinematic copy posed at the measured joints)."""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from twin.errors import UsageError
from twin.geometry.box import Box
from twin.perception.camera import CameraModel
from twin.perception.self_filter import KinematicSelfFilter
from twin.rl.features import N_MAX
from twin.rl.observe import SOURCES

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

    def camera_images(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The images the cell's camera delivered to the last observation: depth (m, NaN = no
        return) and colour (RGB uint8, aligned to the depth; None without a colour stream);
        ``(None, None)`` before any (what `clutternav run --dataset` keeps per frame)."""
        if self.last_frame is None:
            return None, None
        colour = getattr(self, "colour", None)
        return self.last_frame.depth, (None if colour is None else colour())

    def _target_slot(self, result: Any) -> int | None:
        """The target by colour (`twin.perception.target`), never from the truth: a world with a
        colour frame aligned to its depth finds it; one without has none."""
        colour = getattr(self, "colour", None)
        if colour is None:
            return None
        from twin.perception.target import find_target

        return find_target(colour(), result)[0]



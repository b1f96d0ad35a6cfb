"""What a removal needs of the world it happens in: a `Cell` (scoring side), and the twin's.

The removal skill plans from what the robot knows (boxes, cloud); the *cell* is what then
scores it. `twin.skill.removal.remove_on` runs every removal — in-process twin, emulated cell,
real cell — through these five things, so a new metric or outcome is one edit:

* ``positions(gone)``: object centroids for scoring (base frame, m), name -> (3,); the twin's
  truth, or perceived centroids of tracked objects on a real cell (``gone``: the object expected
  to have left, for trackers);
* ``lift_track(name)``: the object's height during the lift, where the robot may know it (truth
  mode on a twin), else None (the gripper status alone confirms the lift);
* ``wait_settled(name, success, settle_s, before)``: let the pile come to rest (and a picked
  object land / leave), at most ``settle_s`` of robot time; True when it did;
* ``confirm_removal(...)``: whether the removal really took the object out (`Confirmed`);
* ``time()``: the robot clock (s), ``measured`` (how positions are measured, for the record)
  and ``plans_on_truth`` (True only in truth mode on a twin: the arm then plans around the live
  true poses; everywhere else around the boxes the policy saw).

`SceneCell` is the twin's: ground truth read inside `twin.truth.scoring` blocks, a released object
must land in the bin (then it is taken out of the cell, so the bin never overflows), and with
``score_landed`` (perception) whatever landed in the bin is what was removed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from twin import truth
from twin.geometry.box import Box
from twin.sim.scene import Scene

BIN_WAIT_S = 1.5  # s to wait for a released object to come to rest in the bin
KEEP_AWAKE_S = 0.3  # s after a removal during which objects are kept from sleeping (see Scene.settle)
TRUTH_MEASURED = "ground-truth centroids of the other objects before the removal and after they settle again"


@dataclass(frozen=True)
class Confirmed:
    """A cell's verdict on a removal the skill reported: ``success``, else the ``reason`` and
    ``message`` that replace the skill's; ``taken``: the objects that left the cell with it;
    ``extra``: what else the cell records in the step's outcome (e.g. identity surprises)."""

    success: bool
    reason: str = ""
    message: str = ""
    taken: tuple[str, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict)


class Cell(Protocol):
    """The scoring side of a world (see the module docstring)."""

    measured: str
    plans_on_truth: bool

    def positions(self, gone: str | None = None) -> dict[str, np.ndarray]: ...

    def lift_track(self, name: str | None) -> Callable[[], np.ndarray] | None: ...

    def wait_settled(self, name: str | None, success: bool, settle_s: float, before: dict[str, np.ndarray]) -> bool: ...

    def confirm_removal(self, name: str | None, box: Box, success: bool, before: dict[str, np.ndarray],
                        after: dict[str, np.ndarray]) -> Confirmed: ...

    def time(self) -> float: ...


def settle_until(scene: Scene, done: Callable[[], bool], max_s: float, chunk: int = 25) -> None:
    t_end = scene.time + max_s
    while scene.time < t_end and not done():
        scene.step(chunk)


class SceneCell:
    """The twin's scene as a `Cell`. ``truth_track``: the robot may check a lift on the object's
    true height (source truth; also: the arm plans around the live true poses). ``score_landed``
    (perception): the robot took a detection without knowing which true object it is; the objects
    that landed in the bin are the removed ones (none: ``dropped``)."""

    measured = TRUTH_MEASURED

    def __init__(self, scene: Scene, truth_track: bool = True, score_landed: bool = False) -> None:
        self.scene, self.truth_track, self.score_landed = scene, truth_track, score_landed
        self.plans_on_truth = truth_track
        self._landed: list[str] = []

    def time(self) -> float:
        return self.scene.time

    def positions(self, gone: str | None = None) -> dict[str, np.ndarray]:
        with truth.scoring():
            return {n: self.scene.pos(n) for n in self.scene.present if n != gone}

    def lift_track(self, name: str | None) -> Callable[[], np.ndarray] | None:
        if not self.truth_track or name is None:
            return None
        scene = self.scene
        return lambda: scene.pos(name)  # the robot side reads it: truth mode only (not a scoring read)

    def wait_settled(self, name: str | None, success: bool, settle_s: float, before: dict[str, np.ndarray]) -> bool:
        """A released object must land in the bin (at most `BIN_WAIT_S`); what landed is taken
        out of the cell, then the rest settles (at most ``settle_s``)."""
        sc = self.scene
        candidates = [*before, *([name] if name else [])] if self.score_landed else [str(name)]
        with truth.scoring():
            def landed() -> list[str]:
                return [n for n in candidates if sc.in_bin(n)]

            if success:
                settle_until(sc, lambda: bool(landed()) and sc.at_rest(names=landed()), BIN_WAIT_S)
            self._landed = landed() if success else []
            for n in self._landed:
                sc.delete(n)  # out of the cell (the bin never overflows); wakes the pile
            settled, _ = sc.settle(max_time=settle_s, keep_awake_s=KEEP_AWAKE_S)
        return bool(settled)

    def confirm_removal(self, name: str | None, box: Box, success: bool, before: dict[str, np.ndarray],
                        after: dict[str, np.ndarray]) -> Confirmed:
        if success and not self._landed:
            return Confirmed(False, "dropped", "the object did not land in the bin")
        return Confirmed(success, taken=tuple(self._landed))

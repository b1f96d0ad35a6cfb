"""`World`: what one episode loop needs of the world it runs in, whichever world that is.

A world is a `twin.skill.cell.Cell` (positions for scoring, wait until settled, confirm a
removal, the robot clock) that can also be observed:

* ``observe()`` → `twin.rl.observe.Observation` (its ``source``: the true boxes, or perception on
  the depth camera with the segmented cloud in ``extras["cloud"]``);
* ``truth()`` → the true boxes where there is a truth (a twin, the emulated cell; for scoring and
  display only), None on a real cell;
* ``target`` (the target's name where it is known), ``scenario_name`` / ``scenario_seed``,
  ``target_removed()``, and ``truth_holders``: the objects holding the world's truth, which
  `twin.truth.forbidden` blocks for the whole of a perception-mode episode.

Three worlds implement it: `SimWorld` (the in-process twin, here), and in `hardware.episode.world`
the emulated cell (the twin served as hardware, its truth over the world-state service) and the
camera cell (a RealSense, no truth). `twin.rl.episode.run_episode` is the one loop over them.

`SimWorld` is the twin's scene scored by `twin.skill.cell.SceneCell` and observed by
`twin.rl.observe.Observer`: in truth mode the robot may track a lift on the true height and the
arm plans around the live true poses; in perception mode neither, and whatever lands in the bin
is what was removed.
"""

from __future__ import annotations

from typing import Protocol

import mujoco

from twin import truth
from twin.errors import UsageError
from twin.geometry.box import Box
from twin.rl.observe import Observation, Observer
from twin.sim.scenarios import Scenario
from twin.skill.cell import Cell, SceneCell

CAMERA = "overhead"


class World(Cell, Protocol):
    """A world one episode runs in (see the module docstring)."""

    source: str
    target: str | None
    scenario_name: str
    scenario_seed: int
    truth_holders: tuple[object, ...]

    def observe(self) -> Observation: ...

    def truth(self) -> dict[str, Box] | None: ...

    def target_removed(self) -> bool: ...


def check_camera(scene_model: mujoco.MjModel, source: str) -> None:
    """Perception needs the depth camera: a world given ``source="perception"`` without one is
    refused before anything moves (`UsageError`)."""
    if source == "perception" and mujoco.mj_name2id(scene_model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA) < 0:
        raise UsageError(f"source perception needs the depth camera {CAMERA!r}, and this world has none; "
                         "allowed without a camera: source truth")


class SimWorld(SceneCell):
    """The in-process twin as a `World` (``observer`` fixes the source)."""

    def __init__(self, scenario: Scenario, observer: Observer) -> None:
        check_camera(scenario.scene.model, observer.source)
        perceived = observer.source == "perception"
        super().__init__(scenario.scene, truth_track=not perceived, score_landed=perceived)
        self.observer, self.source = observer, observer.source
        self.target: str | None = scenario.target
        self.scenario_name, self.scenario_seed = scenario.name, scenario.seed
        self.truth_holders: tuple[object, ...] = (scenario.scene,)

    def observe(self) -> Observation:
        return self.observer.observe(self.target)

    def truth(self) -> dict[str, Box] | None:
        with truth.scoring():
            return {b.name: b for b in self.scene.true_boxes()}

    def target_removed(self) -> bool:
        return self.target in self.scene.removed

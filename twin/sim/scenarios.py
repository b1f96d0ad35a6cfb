"""Every scenario by name: the registry, and `make_scenario` that builds and settles one.

Each generator returns the initial object specs and a target name; `make_scenario` builds the
scene and lets it settle until every object is at rest (linear < 5 mm/s, angular < 0.1 rad/s) or
the time limit. The cuboid generators live in `twin.sim.cuboids`.

* ``clutter`` — layered random drop of N cuboids (default 30) over a disc around the pile centre;
* ``pyramid`` — 4×4 + 3×3 + 2×2 + 1 = 30 cuboids at a 12 cm pitch, each upper box on the
  corners of four below (the gaps leave room for the pinch fingers);
* ``stack`` — a single column (default 10);
* ``wall`` — 6 columns × 5 courses, one brick thick, target embedded (not on top, not at the ends);
* ``hw_surface``, ``hw_occluded``, ``hw_perimeter`` — the paper's three hardware-validation
  settings (`twin.sim.hw_scenarios`): target on the surface at the pile's edge, under several
  layers, confined at the perimeter of a less dense single layer;
* ``covered`` — the target, one box on it, free boxes around (the smallest known answer);
* ``ycb`` — layered drop of N YCB objects (default 30; `twin.sim.ycb_piles.ycb_pile`); ``mixed`` —
  YCB objects among cuboids (a third of 30); ``ycb_surface``, ``ycb_occluded``, ``ycb_perimeter``
  — the three hardware settings with YCB objects (`twin.sim.ycb_piles`), whose generators place a
  target of the asked kind themselves. They need data (the YCB models) and take keyword options
  (``ycb_dir``, ``objects``, ``density``), so they are listed in `DATA_SCENARIOS`, not in
  `SCENARIOS` (the self-contained cuboid scenarios).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from twin.errors import UsageError
from twin.sim.compose import ObjectSpec
from twin.sim.cuboids import SIDE_RANGE, TARGET_RGBA, clutter, covered, pyramid, stack, wall
from twin.sim.hw_scenarios import hw_occluded, hw_perimeter, hw_surface
from twin.sim.scene import Scene
from twin.sim.ycb import MeshScene
from twin.sim.ycb_piles import mixed_pile, ycb_occluded, ycb_perimeter, ycb_pile, ycb_surface

__all__ = ["ALL_SCENARIOS", "DATA_SCENARIOS", "PAPER_SCENARIOS", "SCENARIOS", "SIDE_RANGE", "TARGET_RGBA",
           "Layout", "Scenario", "ScenarioInfo", "layout", "make_scenario"]

@dataclass(frozen=True)
class Layout:
    objects: list[ObjectSpec]
    target: str


@dataclass(frozen=True)
class ScenarioInfo:
    generator: Callable[..., tuple[list[ObjectSpec], list[int]]]  # (rng, n, **options)
    default_n: int
    allowed_n: tuple[int, int]  # inclusive range of object counts
    options: tuple[str, ...] = ()  # keyword options the generator accepts
    scene_type: type[Scene] = Scene  # what `make_scenario` builds
    places_target: bool = False  # the generator places the target itself: it is given the target kind


def _hardware_scenarios() -> dict[str, ScenarioInfo]:
    return {"hw_surface": ScenarioInfo(hw_surface, 12, (4, 20)),
            "hw_occluded": ScenarioInfo(hw_occluded, 15, (6, 20)),
            "hw_perimeter": ScenarioInfo(hw_perimeter, 12, (12, 12))}


SCENARIOS: dict[str, ScenarioInfo] = {
    "clutter": ScenarioInfo(clutter, 30, (1, 40)),
    "pyramid": ScenarioInfo(pyramid, 30, (30, 30)),
    "stack": ScenarioInfo(stack, 10, (1, 12)),
    "wall": ScenarioInfo(wall, 30, (30, 30)),
    **_hardware_scenarios(),
    "covered": ScenarioInfo(covered, 3, (2, 6)),
}
PAPER_SCENARIOS = ("clutter", "pyramid", "stack", "wall")  # the paper's simulation settings


def _data_scenarios() -> dict[str, ScenarioInfo]:
    opts = ("ycb_dir", "objects", "density")
    return {"ycb": ScenarioInfo(ycb_pile, 30, (1, 40), opts, MeshScene),
            "mixed": ScenarioInfo(mixed_pile, 30, (3, 40), opts, MeshScene),
            "ycb_surface": ScenarioInfo(ycb_surface, 12, (4, 20), opts, MeshScene, places_target=True),
            "ycb_occluded": ScenarioInfo(ycb_occluded, 15, (6, 20), opts, MeshScene, places_target=True),
            "ycb_perimeter": ScenarioInfo(ycb_perimeter, 10, (6, 16), opts, MeshScene, places_target=True)}


DATA_SCENARIOS: dict[str, ScenarioInfo] = _data_scenarios()
ALL_SCENARIOS: dict[str, ScenarioInfo] = {**SCENARIOS, **DATA_SCENARIOS}


def layout(name: str, seed: int, n: int | None = None, target: str | None = None, **options: Any) -> Layout:
    """The initial (unsettled) layout of a scenario; validates the name, count, options and
    target. ``target`` is an object name or, for mesh scenarios, an object kind (``hammer``: a
    seeded choice among the hammers). Options whose value is None are ignored."""
    if name not in ALL_SCENARIOS:
        raise UsageError(f"unknown scenario {name!r}; allowed: {', '.join(ALL_SCENARIOS)}")
    info = ALL_SCENARIOS[name]
    options = {k: v for k, v in options.items() if v is not None}
    bad = sorted(set(options) - set(info.options))
    if bad:
        raise UsageError(f"scenario {name!r} takes no option {', '.join(bad)}; "
                         f"allowed: {', '.join(info.options) or 'none'}")
    n = info.default_n if n is None else n
    lo, hi = info.allowed_n
    if not lo <= n <= hi:
        raise UsageError(f"scenario {name!r} supports {lo}..{hi} objects, got {n}")
    rng = np.random.default_rng(seed)
    if info.places_target and target is not None:  # a kind or a name of that kind: placed as the target
        specs, candidates = info.generator(rng, n, **options, target_kind=_kind_of(target, options.get("objects")))
        target = specs[int(candidates[0])].name
    else:
        specs, candidates = info.generator(rng, n, **options)
    names = [s.name for s in specs]
    if target is None:
        target = names[int(candidates[int(rng.integers(len(candidates)))])]
    elif target not in names:
        pool = [int(i) for i in candidates if specs[int(i)].kind == target and target != "cuboid"]
        if not pool:
            kinds = sorted({s.kind for s in specs} - {"cuboid"})
            also = f"; kinds {', '.join(kinds)}" if kinds else ""
            raise UsageError(f"unknown target {target!r}; objects are {names[0]} .. {names[-1]}{also}")
        target = names[pool[int(rng.integers(len(pool)))]]
    specs = [s if s.name != target else replace(s, rgba=TARGET_RGBA) for s in specs]
    return Layout(specs, target)


def _kind_of(target: str, objects: Any) -> str:
    """A target given by kind (``hammer``) or by an object name of that kind (``hammer_11``)."""
    from twin.sim.ycb import object_list

    kinds = object_list(objects)
    if target in kinds:
        return target
    base = target.rsplit("_", 1)[0]
    return base if base in kinds else target


@dataclass
class Scenario:
    """A built and settled scenario."""

    name: str
    seed: int
    scene: Scene
    target: str
    settled: bool
    settle_time_s: float


def make_scenario(name: str, seed: int, n: int | None = None, target: str | None = None,
                  with_robot: bool = True, sleep: bool = True, max_settle_s: float = 6.0,
                  **options: Any) -> Scenario:
    """Build and settle a scenario (``options``: the scenario's keyword options, see `layout`)."""
    lay = layout(name, seed, n, target, **options)
    scene_type = ALL_SCENARIOS[name].scene_type
    scene = scene_type.build(lay.objects, with_robot=with_robot, sleep=sleep)
    settled, t = scene.settle(max_time=max_settle_s)
    return Scenario(name, seed, scene, lay.target, settled, t)

"""Seeded scenario generators: the paper's four cuboid arrangements.

Each generator returns the initial object specs and a target name; `make_scenario` builds the
scene and lets it settle until every object is at rest (linear < 5 mm/s, angular < 0.1 rad/s) or
the time limit. Cuboid sides are drawn from U(70, 90) mm, density 140 kg/m³ (paper, Sec. II.B).

* ``clutter`` — layered random drop of N cuboids (default 30) over a disc around the pile centre;
* ``pyramid`` — 4×4 + 3×3 + 2×2 + 1 = 30 cuboids at a 12 cm pitch, each upper box on the
  corners of four below (the gaps leave room for the pinch fingers);
* ``stack`` — a single column (default 10);
* ``wall`` — 6 columns × 5 courses, one brick thick, target embedded (not on top, not at the ends);
* ``hw_surface``, ``hw_occluded``, ``hw_perimeter`` — the paper's three hardware-validation
  settings (`twin.hw_scenarios`): target on the surface at the pile's edge, under several
  layers, confined at the perimeter of a less dense single layer;
* ``ycb`` — layered drop of N YCB objects (default 30; `twin.ycb.ycb_pile`). It needs data (the
  YCB models) and takes keyword options (``ycb_dir``, ``objects``, ``density``), so it is listed
  in `DATA_SCENARIOS`, not in `SCENARIOS` (the self-contained cuboid scenarios).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from twin import physics
from twin.compose import ObjectSpec
from twin.errors import UsageError
from twin.scene import Scene

SIDE_RANGE = (0.070, 0.090)  # m
GAP = 0.001  # m, initial clearance between stacked boxes
TARGET_RGBA = (0.03, 0.03, 0.035, 1.0)  # the paper's black target cuboid (found by colour: twin.perception.target)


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


def _yaw_quat(yaw: float, tilt: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float, float, float]:
    """Quaternion (w,x,y,z) of R = Rz(yaw) · Rx(tilt0) · Ry(tilt1)."""
    def q(axis: int, a: float) -> np.ndarray:
        v = np.zeros(4)
        v[0] = np.cos(a / 2)
        v[1 + axis] = np.sin(a / 2)
        return v

    def mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        w1, x1, y1, z1 = a
        w2, x2, y2, z2 = b
        return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                         w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])

    r = mul(mul(q(2, yaw), q(0, tilt[0])), q(1, tilt[1]))
    return (float(r[0]), float(r[1]), float(r[2]), float(r[3]))


def _vec3(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _vec4(v: np.ndarray) -> tuple[float, float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]), float(v[3]))


def _sides(rng: np.random.Generator) -> tuple[float, float, float]:
    s = rng.uniform(*SIDE_RANGE, size=3)
    return (float(s[0]), float(s[1]), float(s[2]))


def _spec(i: int, size: tuple[float, float, float], pos: tuple[float, float, float],
          quat: tuple[float, float, float, float], rng: np.random.Generator) -> ObjectSpec:
    shade = float(rng.uniform(0.70, 0.95))
    return ObjectSpec(f"box_{i:02d}", size, pos, quat, rgba=(shade, shade * 0.97, shade * 0.9, 1.0))


def clutter(rng: np.random.Generator, n: int) -> tuple[list[ObjectSpec], list[int]]:
    """Layered drop: layers of up to 8 boxes at rejection-sampled positions in a disc of radius
    0.15 m, random yaw and up to 17° tilt, each layer dropped from 6 cm above the settled pile
    below it (physics settles every layer, boxes alone, before the next is spawned)."""
    return drop_layers(rng, [], n), list(range(n))


def drop_layers(rng: np.random.Generator, specs: list[ObjectSpec], count: int, radius: float = 0.15,
                min_sep: float = 0.128, centre: tuple[float, float] = physics.PILE_CENTER,
                layer_size: int = 8) -> list[ObjectSpec]:
    """``specs`` plus ``count`` boxes dropped in settled layers over a disc (see `clutter`)."""
    cx, cy = centre
    specs = list(specs)
    goal = len(specs) + count
    top = max([physics.TABLE_TOP_Z, *(s.pos[2] + 0.5 * max(s.size) for s in specs)])
    while len(specs) < goal:
        placed: list[np.ndarray] = []
        layer: list[ObjectSpec] = []
        for _ in range(min(layer_size, goal - len(specs))):
            for _ in range(500):
                r, a = radius * np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi)
                p = np.array([cx + r * np.cos(a), cy + r * np.sin(a)])
                if all(np.linalg.norm(p - o) >= min_sep for o in placed):
                    break
            else:
                break  # the layer is full: the rest go into the next layer
            placed.append(p)
            tilt = (float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-0.3, 0.3)))
            quat = _yaw_quat(float(rng.uniform(0, 2 * np.pi)), tilt)
            z = top + 0.04 + 0.065
            layer.append(_spec(len(specs) + len(layer), _sides(rng), (float(p[0]), float(p[1]), z), quat, rng))
        specs = _settled(specs + layer)
        top = max(float(max(o.pos[2] for o in specs)) + 0.045, physics.TABLE_TOP_Z)
    return specs


def _settled(specs: list[ObjectSpec], max_time: float = 3.0) -> list[ObjectSpec]:
    """The specs at their poses after settling on the table (boxes alone)."""
    scene = Scene.build(specs, with_robot=False)
    scene.settle(max_time=max_time)
    return [ObjectSpec(o.name, o.size, _vec3(scene.pos(o.name)), _vec4(scene.quat(o.name)), rgba=o.rgba)
            for o in specs]


def _grid_layer(rng: np.random.Generator, k: int, pitch: float, z_floor: np.ndarray | None,
                start: int, centre: tuple[float, float]) -> tuple[list[ObjectSpec], np.ndarray]:
    """A k×k layer of boxes on a grid of ``pitch`` around ``centre``; ``z_floor`` (k×k) is the
    height each box rests on. Returns specs and the tops (k×k)."""
    specs: list[ObjectSpec] = []
    tops = np.zeros((k, k))
    offs = (np.arange(k) - (k - 1) / 2) * pitch
    for a in range(k):
        for b in range(k):
            size = _sides(rng)
            base = physics.TABLE_TOP_Z if z_floor is None else z_floor[a, b]
            z = base + GAP + size[2] / 2
            jitter = rng.uniform(-0.002, 0.002, size=2)
            pos = (centre[0] + offs[a] + jitter[0], centre[1] + offs[b] + jitter[1], float(z))
            quat = _yaw_quat(float(rng.uniform(-0.05, 0.05)))
            specs.append(_spec(start + len(specs), size, pos, quat, rng))
            tops[a, b] = z + size[2] / 2
    return specs, tops


def pyramid(rng: np.random.Generator, n: int) -> tuple[list[ObjectSpec], list[int]]:
    pitch = 0.12  # 3-5 cm gaps: room for the pinch fingers (22 mm)
    specs: list[ObjectSpec] = []
    tops: np.ndarray | None = None
    for k in (4, 3, 2, 1):
        floor: np.ndarray | None = None if tops is None else np.maximum.reduce(
            [tops[:-1, :-1], tops[1:, :-1], tops[:-1, 1:], tops[1:, 1:]])
        layer, tops = _grid_layer(rng, k, pitch, floor, len(specs), physics.PILE_CENTER)
        specs += layer
    return specs, list(range(len(specs)))


def stack(rng: np.random.Generator, n: int) -> tuple[list[ObjectSpec], list[int]]:
    specs: list[ObjectSpec] = []
    z = physics.TABLE_TOP_Z
    cx, cy = physics.PILE_CENTER[0] - 0.08, physics.PILE_CENTER[1]
    for i in range(n):
        size = _sides(rng)
        z += GAP + size[2] / 2
        pos = (cx + float(rng.uniform(-0.002, 0.002)), cy + float(rng.uniform(-0.002, 0.002)), z)
        specs.append(_spec(i, size, pos, _yaw_quat(float(rng.uniform(-0.1, 0.1))), rng))
        z += size[2] / 2
    return specs, list(range(n))


def wall(rng: np.random.Generator, n: int) -> tuple[list[ObjectSpec], list[int]]:
    """A one-brick-thick wall along y: 5 courses of 6 bricks stacked in columns (a stack bond;
    a running bond's end bricks overhang and topple with these random sizes). Target
    candidates: not in the top course and not at the wall's ends (embedded). Pinch grasps close
    across the wall (x); all bricks share one depth so the faces are flush and the fingers fit in
    front of and behind a brick."""
    pitch, courses, per_course = 0.092, 5, 6
    depth = float(rng.uniform(*SIDE_RANGE))  # one depth for every brick: flush wall faces
    cx, cy = physics.PILE_CENTER
    specs: list[ObjectSpec] = []
    embedded: list[int] = []
    prev: list[tuple[float, float]] = []  # (y centre, top z) of the course below
    for c in range(courses):
        shift = 0.0
        row: list[tuple[float, float]] = []
        for k in range(per_course):
            _, sy, sz = _sides(rng)
            size = (depth, sy, sz)
            y = cy + (k - (per_course - 1) / 2) * pitch + shift
            below = [top for (yb, top) in prev if abs(yb - y) < pitch / 2] or [physics.TABLE_TOP_Z]
            z = max(below) + GAP + size[2] / 2
            pos = (cx + float(rng.uniform(-0.002, 0.002)), y + float(rng.uniform(-0.002, 0.002)), z)
            if c < courses - 1 and 0 < k < per_course - 1:
                embedded.append(len(specs))
            specs.append(_spec(len(specs), size, pos, _yaw_quat(float(rng.uniform(-0.04, 0.04))), rng))
            row.append((y, z + size[2] / 2))
        prev = row
    return specs, embedded


def _hardware_scenarios() -> dict[str, ScenarioInfo]:
    from twin.hw_scenarios import hw_occluded, hw_perimeter, hw_surface

    return {"hw_surface": ScenarioInfo(hw_surface, 12, (4, 20)),
            "hw_occluded": ScenarioInfo(hw_occluded, 15, (6, 20)),
            "hw_perimeter": ScenarioInfo(hw_perimeter, 12, (12, 12))}


SCENARIOS: dict[str, ScenarioInfo] = {
    "clutter": ScenarioInfo(clutter, 30, (1, 40)),
    "pyramid": ScenarioInfo(pyramid, 30, (30, 30)),
    "stack": ScenarioInfo(stack, 10, (1, 12)),
    "wall": ScenarioInfo(wall, 30, (30, 30)),
    **_hardware_scenarios(),
}
PAPER_SCENARIOS = ("clutter", "pyramid", "stack", "wall")  # the paper's simulation settings


def _data_scenarios() -> dict[str, ScenarioInfo]:
    from twin.ycb import MeshScene, ycb_pile

    return {"ycb": ScenarioInfo(ycb_pile, 30, (1, 40), ("ycb_dir", "objects", "density"), MeshScene)}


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

"""The paper's four cuboid arrangements, and the building blocks every seeded pile shares.

Cuboid sides are drawn from U(70, 90) mm, density 140 kg/m³ (paper, Sec. II.B). Each generator
takes a seeded ``numpy.random.Generator`` and a count and returns the initial object specs (world
frame, metres) and the indices a target may be drawn from; `twin.sim.scenarios` names them, builds
the scene and lets it settle.

* ``clutter`` — layered random drop of N cuboids over a disc around the pile centre;
* ``pyramid`` — 4×4 + 3×3 + 2×2 + 1 = 30 cuboids at a 12 cm pitch, each upper box on the
  corners of four below (the gaps leave room for the pinch fingers);
* ``stack`` — a single column;
* ``wall`` — 6 columns × 5 courses, one brick thick, target embedded (not on top, not at the ends);
* ``covered`` — the smallest pile whose answer is known: the target, one box resting on it and
  free boxes 18–24 cm away (tests and the tutorial).
"""

from __future__ import annotations

import numpy as np

from twin.sim import physics
from twin.sim.compose import ObjectSpec
from twin.sim.scene import Scene

SIDE_RANGE = (0.070, 0.090)  # m
GAP = 0.001  # m, initial clearance between stacked boxes
TARGET_RGBA = (0.03, 0.03, 0.035, 1.0)  # the paper's black target cuboid (found by colour: twin.perception.target)


def yaw_quat(yaw: float, tilt: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float, float, float]:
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


def random_sides(rng: np.random.Generator) -> tuple[float, float, float]:
    s = rng.uniform(*SIDE_RANGE, size=3)
    return (float(s[0]), float(s[1]), float(s[2]))


def cuboid_spec(i: int, size: tuple[float, float, float], pos: tuple[float, float, float],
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
            quat = yaw_quat(float(rng.uniform(0, 2 * np.pi)), tilt)
            z = top + 0.04 + 0.065
            pos = (float(p[0]), float(p[1]), z)
            layer.append(cuboid_spec(len(specs) + len(layer), random_sides(rng), pos, quat, rng))
        specs = settled_specs(specs + layer)
        top = max(float(max(o.pos[2] for o in specs)) + 0.045, physics.TABLE_TOP_Z)
    return specs


def settled_specs(specs: list[ObjectSpec], max_time: float = 3.0) -> list[ObjectSpec]:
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
            size = random_sides(rng)
            base = physics.TABLE_TOP_Z if z_floor is None else z_floor[a, b]
            z = base + GAP + size[2] / 2
            jitter = rng.uniform(-0.002, 0.002, size=2)
            pos = (centre[0] + offs[a] + jitter[0], centre[1] + offs[b] + jitter[1], float(z))
            quat = yaw_quat(float(rng.uniform(-0.05, 0.05)))
            specs.append(cuboid_spec(start + len(specs), size, pos, quat, rng))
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
        size = random_sides(rng)
        z += GAP + size[2] / 2
        pos = (cx + float(rng.uniform(-0.002, 0.002)), cy + float(rng.uniform(-0.002, 0.002)), z)
        specs.append(cuboid_spec(i, size, pos, yaw_quat(float(rng.uniform(-0.1, 0.1))), rng))
        z += size[2] / 2
    return specs, list(range(n))


def covered(rng: np.random.Generator, n: int) -> tuple[list[ObjectSpec], list[int]]:
    """The target (``box_00``) on the table, ``box_01`` resting on it, ``n − 2`` free boxes
    around at 18–24 cm: taking ``box_01`` exposes the target, a free box changes nothing."""
    cx, cy = physics.PILE_CENTER[0] - 0.05, physics.PILE_CENTER[1]
    z0 = physics.TABLE_TOP_Z
    base, top = random_sides(rng), random_sides(rng)
    specs = [cuboid_spec(0, base, (cx, cy, z0 + GAP + base[2] / 2), yaw_quat(float(rng.uniform(-0.2, 0.2))), rng),
             cuboid_spec(1, top, (cx + float(rng.uniform(-0.005, 0.005)), cy + float(rng.uniform(-0.005, 0.005)),
                                  z0 + 2 * GAP + base[2] + top[2] / 2), yaw_quat(float(rng.uniform(-0.2, 0.2))), rng)]
    for i in range(2, n):
        a = float(rng.uniform(-0.4, 0.4)) + (i - 2) * 2 * np.pi / max(n - 2, 1) + np.pi / 2
        r = float(rng.uniform(0.18, 0.24))
        size = random_sides(rng)
        pos = (cx + r * np.cos(a), cy + r * np.sin(a), z0 + GAP + size[2] / 2)
        specs.append(cuboid_spec(i, size, pos, yaw_quat(float(rng.uniform(-0.3, 0.3))), rng))
    return specs, [0]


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
            _, sy, sz = random_sides(rng)
            size = (depth, sy, sz)
            y = cy + (k - (per_course - 1) / 2) * pitch + shift
            below = [top for (yb, top) in prev if abs(yb - y) < pitch / 2] or [physics.TABLE_TOP_Z]
            z = max(below) + GAP + size[2] / 2
            pos = (cx + float(rng.uniform(-0.002, 0.002)), y + float(rng.uniform(-0.002, 0.002)), z)
            if c < courses - 1 and 0 < k < per_course - 1:
                embedded.append(len(specs))
            specs.append(cuboid_spec(len(specs), size, pos, yaw_quat(float(rng.uniform(-0.04, 0.04))), rng))
            row.append((y, z + size[2] / 2))
        prev = row
    return specs, embedded

"""The paper's hardware-validation settings (its Sec. IV, "Sim-to-Real Action Transfer"), seeded.

The paper ran 3D-printed cuboids (70–90 mm) on a real UR5e + 3F in three kinds of clutter; its
table gives the removals to reach the black target and the objects moved by more than 5 cm:

* ``hw_surface`` — "target on the periphery of the clutter", retrieved directly (paper: 1
  removal, 0 moved): a two-layer drop of N−1 boxes (disc of 0.13 m) and the target dropped last
  onto the pile's rim, 0.10–0.14 m from its centre, so it lies on top at the edge;
* ``hw_occluded`` — "multi-layer occlusion" (paper: 6.67 removals, 0.5 moved): the target flat
  on the table at the pile centre, then N−1 boxes dropped over it in settled layers of five
  (disc of 0.09 m), so that several lie on it;
* ``hw_perimeter`` — "less dense clutter but with confined target objects" (paper: 5.25
  removals, 0.25 moved): one layer of 3 × 4 boxes on a 115 mm grid (25–45 mm gaps: room for a
  finger), the target in the middle of a long edge with its three neighbours pulled in to
  5–12 mm (too narrow for a 22 mm finger): boxed in on three sides, the fourth open.

Sizes and density are the paper's (U(70, 90) mm, 140 kg/m³); the layouts are ours (the paper
shows photographs, not coordinates).
"""

from __future__ import annotations

import numpy as np

from twin.sim import physics
from twin.sim.compose import ObjectSpec
from twin.sim.cuboids import GAP, cuboid_spec, drop_layers, random_sides, settled_specs, yaw_quat

PERIMETER_PITCH = 0.115  # m
CONFINE_GAP = (0.005, 0.012)  # m between the perimeter target and its three neighbours


def hw_surface(rng: np.random.Generator, n: int) -> tuple[list[ObjectSpec], list[int]]:
    specs = drop_layers(rng, [], n - 1, radius=0.13, min_sep=0.11)
    cx, cy = physics.PILE_CENTER
    a, r = rng.uniform(0, 2 * np.pi), rng.uniform(0.10, 0.14)
    p = np.array([cx + r * np.cos(a), cy + r * np.sin(a)])
    size = random_sides(rng)
    near = [s for s in specs if np.linalg.norm(np.asarray(s.pos[:2]) - p) < 0.08]
    base = max([physics.TABLE_TOP_Z, *(s.pos[2] + 0.5 * max(s.size) for s in near)])
    quat = yaw_quat(float(rng.uniform(0, 2 * np.pi)))
    target = cuboid_spec(n - 1, size, (float(p[0]), float(p[1]), float(base + 0.5 * max(size) + 0.01)), quat, rng)
    return settled_specs([*specs, target]), [n - 1]


def hw_occluded(rng: np.random.Generator, n: int) -> tuple[list[ObjectSpec], list[int]]:
    cx, cy = physics.PILE_CENTER
    size = random_sides(rng)
    jitter = rng.uniform(-0.01, 0.01, 2)
    pos = (cx + float(jitter[0]), cy + float(jitter[1]), physics.TABLE_TOP_Z + GAP + size[2] / 2)
    target = cuboid_spec(0, size, pos, yaw_quat(float(rng.uniform(0, 2 * np.pi))), rng)
    return drop_layers(rng, [target], n - 1, radius=0.09, min_sep=0.085, layer_size=5), [0]


def hw_perimeter(rng: np.random.Generator, n: int) -> tuple[list[ObjectSpec], list[int]]:
    cx, cy = physics.PILE_CENTER
    pitch, rows, cols = PERIMETER_PITCH, 3, 4
    sizes = [random_sides(rng) for _ in range(rows * cols)]
    edge = [i * cols + j for i in (0, rows - 1) for j in range(1, cols - 1)]
    t = edge[int(rng.integers(len(edge)))]
    ti, tj = divmod(t, cols)
    centres = {(i, j): np.array([(i - (rows - 1) / 2) * pitch, (j - (cols - 1) / 2) * pitch])
               for i in range(rows) for j in range(cols)}
    for (i, j), axis in (((ti, tj - 1), 1), ((ti, tj + 1), 1), ((1, tj), 0)):  # the three that box it in
        gap = rng.uniform(*CONFINE_GAP)
        reach = 0.5 * sizes[t][axis] + 0.5 * sizes[i * cols + j][axis] + gap
        d = centres[(i, j)] - centres[(ti, tj)]
        centres[(i, j)] = centres[(ti, tj)] + d / np.linalg.norm(d) * reach
    specs: list[ObjectSpec] = []
    for i in range(rows):
        for j in range(cols):
            size = sizes[i * cols + j]
            jit = rng.uniform(-0.002, 0.002, 2)
            c = centres[(i, j)] + jit
            pos = (cx + float(c[0]), cy + float(c[1]), physics.TABLE_TOP_Z + GAP + size[2] / 2)
            specs.append(cuboid_spec(len(specs), size, pos, yaw_quat(float(rng.uniform(-0.04, 0.04))), rng))
    return settled_specs(specs), [t]

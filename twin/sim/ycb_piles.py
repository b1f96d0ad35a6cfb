"""Seeded piles with YCB objects: the ``ycb`` drop, ``mixed`` (YCB among cuboids), and the paper's
three hardware settings with YCB objects (``ycb_surface``, ``ycb_occluded``, ``ycb_perimeter``).

Every pile is built by `drop`: objects are spawned in layers of up to ``layer_size``, each in a
resting-like orientation (a box face down with probability ∝ its area, random yaw, ≤ 17° tilt),
at rejection-sampled centres in a disc around ``centre`` whose world AABBs (grown 5 mm) do not
overlap, 1 cm above the settled pile's top, and the layer settles (physics, objects alone) before
the next. World frame = UR5e base frame, m; the table top is z = −0.30.

* ``ycb`` — N objects drawn uniformly from ``objects`` (names or the ``paper`` preset) over a
  disc of 0.15 m;
* ``mixed`` — N objects, a third of them (seeded positions in the drop order) YCB objects and
  the rest the paper's cuboids (sides U(70, 90) mm, 140 kg/m³), over a disc of 0.15 m;
* ``ycb_surface`` — the paper's "target on the periphery": N−1 objects over a disc of 0.13 m,
  then the target dropped last onto the pile's rim, 0.10–0.14 m from its centre;
* ``ycb_occluded`` — "multi-layer occlusion": the target flat (its largest face down) on the
  table at the centre, then N−1 objects over a disc of 0.09 m in layers of five;
* ``ycb_perimeter`` — "confined at the perimeter of a less dense pile": one layer of N−1 objects
  over a disc of 0.22 m (what does not fit lands on top), the target lying flat just outside its
  rim in a seeded direction to one side of the pile (±y ± 27°, within the arm's reach), its long
  side along the rim, and (up to) its three nearest neighbours that can be moved without landing
  in another object moved towards it (along the line between the centres, bisected on the nearest
  surface samples) until 5–12 mm separate their shapes — too narrow for a finger — then settled.

The generators that place a target know its kind (``target_kind``, e.g. ``hammer``; otherwise a
seeded draw from ``objects``) and return its index as the only target candidate.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from twin.errors import UsageError
from twin.sim import physics
from twin.sim.compose import ObjectSpec
from twin.sim.cuboids import cuboid_spec, random_sides
from twin.sim.mesh_surface import shape_of
from twin.sim.ycb import RGBA, MeshScene, YcbModel, load, object_list, resolve_dir

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
Maker = Callable[[int, Vec3, Quat], ObjectSpec]  # (index, pos, quat) -> the object's spec
Item = tuple[Vec3, Maker]  # (box size, maker)
CONFINE_GAP = (0.005, 0.012)  # m between the perimeter target and its three neighbours


def _drop_quat(rng: np.random.Generator, size: Vec3) -> Quat:
    """A resting-like orientation: box axis k points up (±) with probability ∝ the area of the
    face it is normal to, then a random yaw and up to 17° tilt. Quaternion (w, x, y, z)."""
    area = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]])
    k = int(rng.choice(3, p=area / area.sum()))
    up = np.zeros(3)
    up[k] = 1.0 if rng.uniform() < 0.5 else -1.0
    align, _ = Rotation.align_vectors([[0.0, 0.0, 1.0]], [up])
    tilt = Rotation.from_euler("xy", rng.uniform(-0.3, 0.3, size=2))
    rot = Rotation.from_euler("z", rng.uniform(0, 2 * np.pi)) * tilt * align
    x, y, z, w = rot.as_quat()
    return (float(w), float(x), float(y), float(z))


def _half(quat: Quat, size: Vec3) -> np.ndarray:
    return np.abs(Rotation.from_quat(quat, scalar_first=True).as_matrix()) @ (0.5 * np.array(size))


def _support(quat: Quat, size: Vec3, u: np.ndarray) -> float:
    """Half the extent (m) of the rotated box along the horizontal unit direction ``u``."""
    R = Rotation.from_quat(quat, scalar_first=True).as_matrix()
    return float(np.abs(R[:2, :].T @ u) @ (0.5 * np.array(size)))


def settle(specs: list[ObjectSpec], max_time: float = 3.0) -> list[ObjectSpec]:
    """The specs at their poses after settling on the table (objects alone, meshes included)."""
    scene = MeshScene.build(specs, with_robot=False)
    scene.settle(max_time=max_time)
    return [replace(s, pos=tuple(float(v) for v in scene.pos(s.name)),  # type: ignore[arg-type]
                    quat=tuple(float(v) for v in scene.quat(s.name))) for s in specs]  # type: ignore[arg-type]


def top_of(specs: list[ObjectSpec]) -> float:
    """Highest point (m) of the specs' boxes, at least the table top."""
    return max([physics.TABLE_TOP_Z, *(s.pos[2] + _half(s.quat, s.size)[2] for s in specs)])


def drop(rng: np.random.Generator, items: list[Item], base: list[ObjectSpec] | None = None, radius: float = 0.15,
         layer_size: int = 8, centre: tuple[float, float] = physics.PILE_CENTER) -> list[ObjectSpec]:
    """``base`` plus the ``items`` dropped in settled layers (module docstring)."""
    specs = list(base or [])
    top, k = top_of(specs), 0
    while k < len(items):
        layer: list[ObjectSpec] = []
        rects: list[tuple[np.ndarray, np.ndarray]] = []
        while len(layer) < layer_size and k < len(items):
            size, make = items[k]
            quat = _drop_quat(rng, size)
            half = _half(quat, size)
            for _ in range(200):
                r, a = radius * np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi)
                p = np.array([centre[0] + r * np.cos(a), centre[1] + r * np.sin(a)])
                lo, hi = p - half[:2] - 0.005, p + half[:2] + 0.005
                if all(np.any(lo > h) or np.any(hi < lo_) for lo_, h in rects):
                    break
            else:
                break  # the layer is full
            rects.append((lo, hi))
            layer.append(make(len(specs) + len(layer), (float(p[0]), float(p[1]), float(top + 0.01 + half[2])), quat))
            k += 1
        specs = settle(specs + layer)
        top = top_of(specs)
    return specs


def _ycb_item(model: YcbModel) -> Item:
    def make(i: int, pos: Vec3, quat: Quat) -> ObjectSpec:
        return model.spec(f"{model.name}_{i:02d}", pos, quat, RGBA.get(model.name, (0.8, 0.8, 0.8, 1.0)))

    return model.size, make


def _cuboid_item(rng: np.random.Generator) -> Item:
    size, shade = random_sides(rng), np.random.default_rng(rng.integers(2**31))

    def make(i: int, pos: Vec3, quat: Quat) -> ObjectSpec:
        return cuboid_spec(i, size, pos, quat, shade)

    return size, make


def _models(ycb_dir: str | None, objects: str | None, density: float | None) -> list[YcbModel]:
    root = resolve_dir(ycb_dir)
    return [load(root, name, density) for name in object_list(objects)]


def _kind(models: list[YcbModel], rng: np.random.Generator, target_kind: str | None) -> YcbModel:
    """The model of the target: ``target_kind``, else a seeded draw."""
    if target_kind is None:
        return models[int(rng.integers(len(models)))]
    for m in models:
        if m.name == target_kind:
            return m
    raise UsageError(f"unknown target {target_kind!r}; kinds: {', '.join(m.name for m in models)}")


def ycb_pile(rng: np.random.Generator, n: int, ycb_dir: str | None = None, objects: str | None = None,
             density: float | None = None) -> tuple[list[ObjectSpec], list[int]]:
    """``ycb``: ``n`` objects drawn uniformly from ``objects`` (module docstring)."""
    models = _models(ycb_dir, objects, density)
    kinds = rng.integers(len(models), size=n)
    return drop(rng, [_ycb_item(models[int(k)]) for k in kinds]), list(range(n))


def mixed_pile(rng: np.random.Generator, n: int, ycb_dir: str | None = None, objects: str | None = None,
               density: float | None = None) -> tuple[list[ObjectSpec], list[int]]:
    """``mixed``: a third YCB objects, the rest cuboids, in one drop (module docstring)."""
    models = _models(ycb_dir, objects, density)
    meshes = set(rng.choice(n, size=max(1, n // 3), replace=False).tolist())
    items = [_ycb_item(models[int(rng.integers(len(models)))]) if i in meshes else _cuboid_item(rng)
             for i in range(n)]
    return drop(rng, items), list(range(n))


def ycb_surface(rng: np.random.Generator, n: int, ycb_dir: str | None = None, objects: str | None = None,
                density: float | None = None, target_kind: str | None = None) -> tuple[list[ObjectSpec], list[int]]:
    """``ycb_surface``: the target dropped last on the pile's rim (module docstring)."""
    models = _models(ycb_dir, objects, density)
    target = _kind(models, rng, target_kind)
    specs = drop(rng, [_ycb_item(models[int(k)]) for k in rng.integers(len(models), size=n - 1)], radius=0.13)
    a, r = rng.uniform(0, 2 * np.pi), rng.uniform(0.10, 0.14)
    cx, cy = physics.PILE_CENTER
    rim = (float(cx + r * np.cos(a)), float(cy + r * np.sin(a)))
    return drop(rng, [_ycb_item(target)], specs, radius=0.0, centre=rim), [n - 1]


def ycb_occluded(rng: np.random.Generator, n: int, ycb_dir: str | None = None, objects: str | None = None,
                 density: float | None = None, target_kind: str | None = None) -> tuple[list[ObjectSpec], list[int]]:
    """``ycb_occluded``: the target flat at the centre, the rest dropped over it (module docstring)."""
    models = _models(ycb_dir, objects, density)
    target = _kind(models, rng, target_kind)
    yaw = Rotation.from_euler("z", rng.uniform(0, 2 * np.pi))
    x, y, z, w = yaw.as_quat()  # the box's third axis (shortest) up: its largest face on the table
    cx, cy = physics.PILE_CENTER
    flat = target.spec(f"{target.name}_00", (cx, cy, physics.TABLE_TOP_Z + 0.001 + 0.5 * target.size[2]),
                       (float(w), float(x), float(y), float(z)), RGBA.get(target.name, (0.8, 0.8, 0.8, 1.0)))
    others = [_ycb_item(models[int(k)]) for k in rng.integers(len(models), size=n - 1)]
    return drop(rng, others, settle([flat]), radius=0.09, layer_size=5), [0]


def ycb_perimeter(rng: np.random.Generator, n: int, ycb_dir: str | None = None, objects: str | None = None,
                  density: float | None = None, target_kind: str | None = None) -> tuple[list[ObjectSpec], list[int]]:
    """``ycb_perimeter``: one sparse layer, the target at its rim boxed in by three neighbours
    (module docstring)."""
    models = _models(ycb_dir, objects, density)
    target = _kind(models, rng, target_kind)
    items = [_ycb_item(models[int(k)]) for k in rng.integers(len(models), size=n - 1)]
    specs = drop(rng, items, radius=0.22, layer_size=n)
    c = np.array(physics.PILE_CENTER)
    a = float(rng.choice([-0.5, 0.5]) * np.pi + rng.uniform(-0.15, 0.15) * np.pi)  # to a side: within reach
    u_out = np.array([np.cos(a), np.sin(a)])
    x, y, z, w = Rotation.from_euler("z", a + 0.5 * np.pi).as_quat()  # flat, its long side along the rim
    quat = (float(w), float(x), float(y), float(z))
    half_t = _half(quat, target.size)
    side = np.array([-u_out[1], u_out[0]])
    lane = [sp for sp in specs  # objects beside the ray from the centre, where the target will lie
            if abs(float((np.asarray(sp.pos[:2]) - c) @ side)) < _support(sp.quat, sp.size, side)
            + 0.5 * target.size[0]]
    rim = max([float((np.asarray(sp.pos[:2]) - c) @ u_out) + _support(sp.quat, sp.size, u_out) for sp in lane] or [0.0])
    tp = c + (rim + _support(quat, target.size, u_out) + 0.02) * u_out
    specs.append(target.spec(f"{target.name}_{n - 1:02d}", (float(tp[0]), float(tp[1]),
                                                                physics.TABLE_TOP_Z + 0.01 + float(half_t[2])),
                             quat, RGBA.get(target.name, (0.8, 0.8, 0.8, 1.0))))
    near = sorted(range(n - 1), key=lambda i: float(np.linalg.norm(np.asarray(specs[i].pos[:2]) - tp)))
    tree = cKDTree(_surface(specs[-1]))
    pulled = 0
    for i in near:  # pulled in along the line between the centres, to a gap of 5-12 mm between the shapes
        if pulled == 3:
            break
        d = np.asarray(specs[i].pos[:2]) - tp
        u = np.array([*(d / max(float(np.linalg.norm(d)), 1e-9)), 0.0])
        gap, lo, hi = float(rng.uniform(*CONFINE_GAP)), 0.0, float(np.linalg.norm(d)) + 0.3
        for _ in range(30):  # bisection on the centre distance: the nearest surface points `gap` apart
            mid = 0.5 * (lo + hi)
            at = replace(specs[i], pos=(float(tp[0] + mid * u[0]), float(tp[1] + mid * u[1]), specs[i].pos[2]))
            lo, hi = (mid, hi) if float(tree.query(_surface(at))[0].min()) < gap else (lo, mid)
        moved = replace(specs[i], pos=(float(tp[0] + hi * u[0]), float(tp[1] + hi * u[1]), specs[i].pos[2]))
        pts = _surface(moved)
        if all(float(cKDTree(_surface(o)).query(pts)[0].min()) > 0.003 for j, o in enumerate(specs[:-1]) if j != i):
            specs[i], pulled = moved, pulled + 1  # (one that would land in another object stays where it was)
    return settle(specs), [n - 1]


def _surface(spec: ObjectSpec) -> np.ndarray:
    """The outer surface samples of ``spec`` at its pose (base frame, m)."""
    R = Rotation.from_quat(spec.quat, scalar_first=True).as_matrix()
    return np.asarray(spec.pos) + shape_of(spec.meshes)[0] @ R.T

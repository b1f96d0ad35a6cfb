"""Mesh neighbours as the fingers meet them: landing, yielding and sweeping, on surface points.

A mesh neighbour's box is a loose bound of its shape, so the fingers are tested against its
outer surface samples (`twin.sim.mesh_surface`, base frame, m; 6 mm apart, so every finger part
— `twin.robot.pinch_model.finger_parts`: knuckle, phalanges, pad, a tighter model of a slanted
finger than one box — grows by ``margin``, half that spacing, and one sample inside counts).

As for cuboids (`twin.skill.grasp_rank`), a finger that meets a neighbour either *yields* it or
*lands* on it. It yields — shoves it aside and keeps its depth — when the neighbour carries
nothing (`twin.skill.mesh_support.resting_on`), the surface it meets is steep (every sample
inside the part has an outward normal more than ``yield_tilt`` from vertical: no flattish top
to land on, the finger slides down its side) and the shove is short: the samples lie at most
``max_push`` inside the part's sides (the lateral depth min(h_x − |x|, h_y − |y|) in the part's
frame). Otherwise it lands: the part must back off along its approach until the deepest sample
is clear (the retreat).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.geometry.box import Box
from twin.geometry.obb import OBB
from twin.geometry.point_obstacles import PointObstacles, Spheres, spheres_of
from twin.geometry.transforms import quat_to_matrix
from twin.skill.mesh_support import resting_on, surface


@dataclass
class MeshNeighbour:
    """One mesh neighbour: its surface samples and normals (base frame) and whether it carries
    another object (then it never yields)."""

    name: str
    points: PointObstacles
    normals: np.ndarray
    loaded: bool


def neighbours(box: Box, meshy: list[Box], near: list[Box], radius: float = 0.2) -> list[MeshNeighbour]:
    """The mesh neighbours in ``meshy`` (those within ``radius`` horizontally of ``box``); ``near``
    are all objects around, for whether something rests on each."""
    c0 = np.asarray(box.pos, float)
    out = []
    for o in meshy:
        P = surface(o)
        R = quat_to_matrix(o.quat)
        N = np.asarray(o.normals, float) @ R.T if o.normals is not None else np.zeros_like(P)
        keep = np.linalg.norm(P[:, :2] - c0[:2], axis=1) < radius
        if keep.any():
            others = [b for b in [box, *near] if b.name != o.name]
            out.append(MeshNeighbour(o.name, PointObstacles(P[keep], keep=1, depth=0.0), N[keep],
                                     bool(resting_on(o, others))))
    return out


def _inside(n: MeshNeighbour, parts: list[OBB], spheres: Spheres) -> list[np.ndarray]:
    """Per part: the indices of the neighbour's samples inside it (``spheres``: the parts')."""
    out = []
    for b, idx in zip(parts, n.points.near(parts, spheres=spheres), strict=True):
        if not idx:
            out.append(np.zeros(0, int))
            continue
        local = n.points.local(b, idx)
        out.append(np.asarray(idx)[np.all(np.abs(local) <= b.half, axis=1)])
    return out


def meet(ns: list[MeshNeighbour], parts: list[OBB], yield_tilt: float, max_push: float
         ) -> tuple[np.ndarray, list[dict[str, float]]]:
    """For each part: the retreat (m) along its −z that clears the neighbours it lands on, and
    the neighbours it yields (name → lateral shove, m)."""
    back = np.zeros(len(parts))
    shoves: list[dict[str, float]] = [{} for _ in parts]
    if not parts:
        return back, shoves
    steep, spheres = np.cos(yield_tilt), spheres_of(parts)
    for n in ns:
        for i, (b, idx) in enumerate(zip(parts, _inside(n, parts, spheres), strict=True)):
            if not len(idx):
                continue
            local = (n.points.points[idx] - b.centre) @ b.R
            lateral = float(np.max(np.min(b.half[:2] - np.abs(local[:, :2]), axis=1)))
            if not n.loaded and float(np.max(n.normals[idx, 2])) < steep and lateral <= max_push:
                shoves[i][n.name] = max(shoves[i].get(n.name, 0.0), lateral)
            else:
                back[i] = max(back[i], float(np.max(b.half[2] - local[:, 2])))
    return back, shoves


def hits(ns: list[MeshNeighbour], boxes: list[OBB]) -> np.ndarray:
    """Per box: some neighbour's sample lies inside it (bool)."""
    out = np.zeros(len(boxes), bool)
    spheres = spheres_of(boxes) if boxes else None
    for n in ns:
        out |= n.points.hits(boxes, spheres)
    return out


def gap(ns: list[MeshNeighbour], boxes: list[OBB], cap: float) -> np.ndarray:
    """Per box: the distance (m, at most ``cap``) to the nearest sample of any neighbour."""
    out = np.full(len(boxes), cap)
    spheres = spheres_of(boxes) if boxes else None
    for n in ns:
        out = np.minimum(out, n.points.gap(boxes, cap, spheres))
    return out

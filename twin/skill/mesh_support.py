"""What rests on an object, from surface points, and which mesh objects are boxes (pure numpy).

`box_like`: a mesh object whose surface samples all lie on its box's faces (within ``tol``; a
share ``share`` of them at least) is planned, pushed and tipped as a cuboid (a foam brick, a
gelatin box): its box is its shape.

A mesh object's box is a loose bound of its shape (a hammer's box is mostly air), so the box test
of `twin.skill.grasp_rank.resting` would call a cuboid beside a hammer's handle "covered". Here
every object is its surface (`surface`: a mesh's samples, `Box.points`; a cuboid's six faces on a
``spacing`` grid), base frame, m. The object's upper surface is a height map: for each
``cell`` × ``cell`` column of the table plane the highest of its points, top(i, j), over the
footprint less its rim of cells (which a neighbour standing beside it shares). Another object
rests on it when at least ``min_points`` of its points lie over that footprint within
[−``below``, ``gap``] of the height map (touching it from above) and its centre is higher.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from twin.geometry.box import Box
from twin.geometry.transforms import quat_to_matrix


def box_like(box: Box, tol: float = 0.004, share: float = 0.97) -> bool:
    """True for a cuboid, or a mesh object whose surface points lie on its box's faces (module
    docstring)."""
    if box.points is None:
        return True
    half = 0.5 * np.asarray(box.size, float)
    gap = np.min(half - np.abs(np.asarray(box.points, float)), axis=1)  # distance to the nearest face
    return bool(np.mean(gap <= tol) >= share)


def as_cuboid(box: Box) -> Box:
    """``box`` without its shape when it is `box_like` (planned as a cuboid), else unchanged."""
    return replace(box, points=None, normals=None, com=None) if box.points is not None and box_like(box) else box


def surface(box: Box, spacing: float = 0.0075) -> np.ndarray:
    """Surface points (P, 3) of ``box`` in the base frame: its mesh samples, or its faces on a grid
    of ``spacing`` (finer than `resting_on`'s 1 cm cells, so that every cell under a face holds a
    sample; at the cell size itself rounding leaves whole rows of cells empty)."""
    R = quat_to_matrix(box.quat)
    c = np.asarray(box.pos, float)
    if box.points is not None:
        return c + np.asarray(box.points, float) @ R.T
    half = 0.5 * np.asarray(box.size, float)
    faces = []
    for k in range(3):
        i, j = (m for m in range(3) if m != k)
        u = np.linspace(-half[i], half[i], max(2, int(np.ceil(2 * half[i] / spacing)) + 1))
        v = np.linspace(-half[j], half[j], max(2, int(np.ceil(2 * half[j] / spacing)) + 1))
        uu, vv = (g.ravel() for g in np.meshgrid(u, v, indexing="ij"))
        for s in (-1.0, 1.0):
            local = np.zeros((len(uu), 3))
            local[:, k], local[:, i], local[:, j] = s * half[k], uu, vv
            faces.append(local)
    return c + np.vstack(faces) @ R.T


def resting_on(box: Box, others: list[Box], cell: float = 0.01, gap: float = 0.012, below: float = 0.004,
               min_points: int = 3, bearing: bool = False) -> list[str]:
    """Names of the objects in ``others`` that rest on ``box`` (module docstring). With
    ``bearing``, only those whose centre of mass lies over the footprint (its cells, grown by one
    cell): ``box`` carries them. One that touches it with an end while its centre of mass lies
    beyond is held by its other supports, and lifting ``box`` only lets that end down."""
    P = surface(box)
    keys = np.floor(P[:, :2] / cell).astype(np.int64)
    flat = keys[:, 0] * 1_000_003 + keys[:, 1]
    order = np.argsort(flat, kind="stable")
    flat_sorted, z_sorted = flat[order], P[order, 2]
    cells, start = np.unique(flat_sorted, return_index=True)
    top = np.maximum.reduceat(z_sorted, start)
    inner = np.ones(len(cells), bool)  # the footprint less its rim: a neighbour beside it shares rim cells
    for d in (1, -1, 1_000_003, -1_000_003):
        at = np.clip(np.searchsorted(cells, cells + d), 0, len(cells) - 1)
        inner &= cells[at] == cells + d
    cells, top = cells[inner], top[inner]
    if not len(cells):
        return []
    out = []
    for o in others:
        if float(o.pos[2]) <= float(box.pos[2]):
            continue
        Q = surface(o)
        qk = np.floor(Q[:, :2] / cell).astype(np.int64)
        qf = qk[:, 0] * 1_000_003 + qk[:, 1]
        at = np.searchsorted(cells, qf)
        at = np.clip(at, 0, len(cells) - 1)
        over = cells[at] == qf
        dz = Q[over, 2] - top[at[over]]
        if int(np.count_nonzero((dz >= -below) & (dz <= gap))) < min_points:
            continue
        if bearing and not _over(cells, com_of(o)[:2], cell):
            continue
        out.append(o.name)
    return out


def com_of(box: Box) -> np.ndarray:
    """The centre of mass of ``box`` (base frame, m): its mesh's, else its centre."""
    if box.com is None:
        return np.asarray(box.pos, float)
    return np.asarray(box.pos, float) + quat_to_matrix(box.quat) @ np.asarray(box.com, float)


def _over(cells: np.ndarray, xy: np.ndarray, cell: float) -> bool:
    """Whether the point ``xy`` lies in one of the footprint ``cells`` or next to one."""
    k = np.floor(np.asarray(xy) / cell).astype(np.int64)
    near = [(k[0] + i) * 1_000_003 + k[1] + j for i in (-1, 0, 1) for j in (-1, 0, 1)]
    at = np.clip(np.searchsorted(cells, near), 0, len(cells) - 1)
    return bool(np.any(cells[at] == near))

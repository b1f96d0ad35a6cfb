"""Curvature-constrained region growing on an organised point grid: split the cloud into
smooth surfaces (the faces of the cuboids).

Classic region growing (Rabbani et al.) starts at the flattest point, adds a neighbour when its
normal is within ``angle_deg`` of the current point's normal, and lets that neighbour grow the
region further only if its curvature is below ``curvature_max``. Its result is a graph
computation, done here without a Python loop:

1. *seed points* are those with curvature < ``curvature_max``; two 4-neighbour seed points are
   linked when their normals differ by less than ``angle_deg`` and each lies within
   ``plane_tol`` of the other's tangent plane (this cuts steps between touching faces at
   different heights, which a normal test alone cannot see);
2. regions are the connected components of that graph (scipy ``connected_components``);
3. non-seed points (edges, corners) join the neighbouring region whose tangent plane they are
   closest to (within ``plane_tol``), over ``attach_passes`` dilation passes, but grow nothing;
4. regions smaller than ``min_points`` are dropped (label -1).

Labels are renumbered 0..K-1 by first appearance in row-major order: deterministic.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_SHIFTS = ((0, 1), (1, 0), (0, -1), (-1, 0))


def _shift(a: NDArray[Any], dv: int, du: int, fill: object) -> NDArray[Any]:
    """``out[v, u] = a[v + dv, u + du]`` with ``fill`` outside the grid."""
    out = np.full_like(a, fill)
    h, w = a.shape[:2]
    out[max(0, -dv):h - max(0, dv), max(0, -du):w - max(0, du)] = \
        a[max(0, dv):h - max(0, -dv), max(0, du):w - max(0, -du)]
    return out


def region_grow(points: FloatArray, normals: FloatArray, curvature: FloatArray,
                angle_deg: float = 10.0, curvature_max: float = 0.01, plane_tol: float = 0.003,
                min_points: int = 30, attach_passes: int = 3) -> IntArray:
    """Surface label per grid point, (H, W) int64, -1 for unassigned / invalid points."""
    h, w = curvature.shape
    valid = np.all(np.isfinite(normals), axis=2) & np.all(np.isfinite(points), axis=2)
    seed = valid & (curvature < curvature_max)
    cos_max = np.cos(np.deg2rad(angle_deg))
    index = np.arange(h * w).reshape(h, w)
    rows, cols = [], []
    for dv, du in ((0, 1), (1, 0)):
        a = (slice(0, h - dv), slice(0, w - du))
        b = (slice(dv, h), slice(du, w))
        link = seed[a] & seed[b]
        na, nb = normals[a], normals[b]
        diff = points[b] - points[a]
        with np.errstate(invalid="ignore"):
            link &= np.einsum("ijk,ijk->ij", na, nb) > cos_max
            link &= np.abs(np.einsum("ijk,ijk->ij", na, diff)) < plane_tol
            link &= np.abs(np.einsum("ijk,ijk->ij", nb, diff)) < plane_tol
        rows.append(index[a][link])
        cols.append(index[b][link])
    r, c = np.concatenate(rows), np.concatenate(cols)
    graph = coo_matrix((np.ones(len(r), dtype=np.int8), (r, c)), shape=(h * w, h * w))
    _, comp = connected_components(graph, directed=False)
    labels = np.where(seed.ravel(), comp, -1).reshape(h, w)
    labels = _drop_small(labels, min_points)
    for _ in range(attach_passes):
        labels = _attach(labels, points, normals, valid, plane_tol)
    return _renumber(_drop_small(labels, min_points))


def _attach(labels: IntArray, points: FloatArray, normals: FloatArray, valid: NDArray[np.bool_],
            plane_tol: float) -> IntArray:
    """One dilation pass: unlabelled valid points take the label of the 4-neighbour whose
    tangent plane is nearest (if within ``plane_tol``)."""
    free = valid & (labels < 0)
    if not np.any(free):
        return labels
    best = np.full(labels.shape, np.inf)
    new = labels.copy()
    for dv, du in _SHIFTS:
        lab = _shift(labels, dv, du, -1)
        q = _shift(points, dv, du, np.nan)
        nq = _shift(normals, dv, du, np.nan)
        with np.errstate(invalid="ignore"):
            dist = np.abs(np.einsum("ijk,ijk->ij", nq, points - q))
        take = free & (lab >= 0) & (dist < plane_tol) & (dist < best)
        new[take] = lab[take]
        best[take] = dist[take]
    return new


def _drop_small(labels: IntArray, min_points: int) -> IntArray:
    flat = labels.ravel()
    keep = flat >= 0
    counts = np.bincount(flat[keep]) if np.any(keep) else np.zeros(0, dtype=np.int64)
    small = np.zeros(flat.shape, dtype=bool)
    small[keep] = counts[flat[keep]] < min_points
    return np.where(small, -1, flat).reshape(labels.shape)


def _renumber(labels: IntArray) -> IntArray:
    flat = labels.ravel()
    keep = flat >= 0
    out = np.full(flat.shape, -1, dtype=np.int64)
    if np.any(keep):
        uniq, first = np.unique(flat[keep], return_index=True)
        order = np.argsort(first)
        mapping = np.empty(uniq.max() + 1, dtype=np.int64)
        mapping[uniq[order]] = np.arange(len(uniq))
        out[keep] = mapping[flat[keep]]
    return out.reshape(labels.shape)

"""The rectangle of one visible box face ("cap"), with sub-pixel edges and occlusion flags.

Frames: base (m). The cap's points lie on a plane with centroid ``c`` and upward unit normal
``n`` (PCA of the points). In that plane, the rectangle axes ``e1, e2`` come from the
minimum-area rectangle (rotating calipers on the convex hull) of the points.

Edges. Depth pixels sample the face at pixel *centres*, so the outermost cap point lies up to
one grid pitch inside the true edge. Each edge is therefore put halfway between the outermost
cap point and the nearest pixel just outside it: the ray of every pixel in a ring around the cap
is intersected with the cap plane (``o + t·d`` with ``t = n·(c − o) / n·d``, ``o`` the camera
centre) and expressed in the rectangle frame, so the outside pixels are located on the cap plane
whatever surface their depth belongs to. Without outside pixels on that side the edge is put
half a pitch out.

Occlusion. The outside pixels next to an edge tell what bounds the face there: if most of them
see a surface *above* the cap plane (by more than ``occ_tol``) the edge is hidden behind
something higher and is flagged *open* — the face may continue below the occluder. Otherwise
the edge is a true edge of the face (a drop to something lower, or the box's own side face).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

FloatArray = NDArray[np.float64]


@dataclass
class Rect:
    """A planar rectangle: ``centre`` (3,), in-plane axes ``e1, e2`` and normal ``n`` (unit,
    right-handed), full ``extent`` (2,) along (e1, e2), and ``open_edges`` (2, 2) bool
    indexed ``[axis][low side, high side]``."""

    centre: FloatArray
    e1: FloatArray
    e2: FloatArray
    n: FloatArray
    extent: FloatArray
    open_edges: NDArray[np.bool_]


# Directions of the extreme-point prefilter of `min_area_rect`: every point extreme along one of
# them is kept; a hull vertex extreme along none lies within R·(1 − cos(π/32)) < 0.5 % of the
# radius R of the hull's chord between kept neighbours, i.e. it is nearly flat and barely moves
# the edge angles the rectangle is searched over.
_DIRS = np.stack([np.cos(np.arange(32) * np.pi / 16), np.sin(np.arange(32) * np.pi / 16)])


def min_area_rect(xy: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """Centre (2,), extents (2,) and angle (rad) of the smallest rectangle around 2-D points.

    The rectangle has a side on an edge of the convex hull (rotating calipers); the hull is
    taken over the points extreme along 32 directions (`_DIRS`), which holds every hull vertex
    that is not nearly flat, at a cost linear in the points instead of Qhull's on all of them."""
    if len(xy) > 64:
        xy = xy[np.unique(np.argmax(xy @ _DIRS, axis=0))]
    try:
        hull = xy[ConvexHull(xy).vertices]
    except (QhullError, ValueError):
        hull = xy
    edges = np.diff(np.vstack([hull, hull[:1]]), axis=0)
    angles = np.unique(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2))
    c, s = np.cos(angles), np.sin(angles)
    u = hull @ np.stack([c, s])  # (n_hull, n_angles)
    v = hull @ np.stack([-s, c])
    area = np.ptp(u, axis=0) * np.ptp(v, axis=0)
    k = int(np.argmin(area))
    lo = np.array([u[:, k].min(), v[:, k].min()])
    ext = np.array([np.ptp(u[:, k]), np.ptp(v[:, k])])
    mid = lo + ext / 2
    centre = mid[0] * np.array([c[k], s[k]]) + mid[1] * np.array([-s[k], c[k]])
    return centre, ext, float(angles[k])


def plane_of(p: FloatArray, up: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Centroid and unit normal (towards ``up``) of points (N, 3), N ≥ 3, by PCA."""
    c = p.mean(axis=0)
    n = np.linalg.eigh(np.cov((p - c).T))[1][:, 0]
    return c, (n if n @ up > 0 else -n)


def planes_of(points: FloatArray, labels: NDArray[np.integer], n_labels: int,
              up: FloatArray) -> list[tuple[FloatArray, FloatArray]]:
    """`plane_of` for every label ``0 … n_labels − 1`` of ``points`` (N, 3) at once: per-label
    sums of the coordinates and of their products (``np.bincount``) give each centroid ``μ``
    and covariance ``Σ = E[xxᵀ] − μμᵀ``; one batched ``eigh`` gives the normals (smallest
    eigenvector, towards ``up``). Labels < 0 are ignored; every label needs ≥ 3 points."""
    keep = labels >= 0
    lab, p = labels[keep], points[keep].astype(float)
    n = np.bincount(lab, minlength=n_labels).astype(float)[:, None]
    mu = np.stack([np.bincount(lab, p[:, i], n_labels) for i in range(3)], 1) / n
    second = np.empty((n_labels, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            second[:, i, j] = second[:, j, i] = np.bincount(lab, p[:, i] * p[:, j], n_labels) / n[:, 0]
    cov = second - mu[:, :, None] * mu[:, None, :]
    normals = np.linalg.eigh(cov)[1][:, :, 0]
    normals *= np.where(normals @ up > 0, 1.0, -1.0)[:, None]
    return list(zip(mu, normals, strict=True))


def cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """3-vector cross product (np.cross has a large per-call overhead)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def in_plane_basis(n: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Two unit vectors completing the unit normal ``n`` to a right-handed frame."""
    a = cross(n, np.array([0.0, 1.0, 0.0] if abs(n[0]) > 0.9 else [1.0, 0.0, 0.0]))
    a /= np.linalg.norm(a)
    return a, cross(n, a)


def fit_rect(cap: FloatArray, n: FloatArray, ring_rays: FloatArray, ring_points: FloatArray,
             origin: FloatArray, pitch: float, occ_tol: float) -> Rect:
    """Rectangle of the cap points (N, 3) on their plane with normal ``n`` (see module doc).

    ``ring_rays`` (M, 3) are the view rays of the pixels around the cap (any length, from the
    camera centre ``origin``), ``ring_points`` (M, 3) what those pixels see (NaN: nothing),
    ``pitch`` (m) the grid spacing on the cap.
    """
    c = cap.mean(axis=0)
    a, b = in_plane_basis(n)
    _, _, ang = min_area_rect((cap - c) @ np.stack([a, b], 1))
    e1 = np.cos(ang) * a + np.sin(ang) * b
    e2 = cross(n, e1)
    E = np.stack([e1, e2], 1)
    s = (cap - c) @ E
    lo, hi = s.min(axis=0), s.max(axis=0)
    denom = ring_rays @ n
    ok = denom < -1e-9  # rays that meet the upward-facing plane from above
    t = ((c - origin) @ n) / np.where(ok, denom, -1.0)
    q = (origin + t[:, None] * ring_rays - c) @ E
    with np.errstate(invalid="ignore"):
        occluder = ((ring_points - c) @ n) > occ_tol
    q, occluder = q[ok], occluder[ok]
    edges = np.stack([lo, hi], 1)  # (axis, side)
    open_edges = np.zeros((2, 2), dtype=bool)
    for k in (0, 1):
        o = 1 - k
        margin = min(pitch / 2, (hi[o] - lo[o]) / 4)
        in_span = (q[:, o] > lo[o] + margin) & (q[:, o] < hi[o] - margin)
        for side, sgn in ((0, -1.0), (1, 1.0)):
            dist = sgn * (q[:, k] - edges[k, side])
            cand = in_span & (dist > 1e-6)
            d_out = min(float(dist[cand].min()), 1.5 * pitch) if np.any(cand) else pitch
            near = cand & (dist < d_out + pitch)
            if np.any(near):
                open_edges[k, side] = np.mean(occluder[near]) > 0.5
            edges[k, side] += sgn * d_out / 2
    mid = edges.mean(axis=1)
    return Rect(c + E @ mid, e1, e2, n, edges[:, 1] - edges[:, 0], open_edges)


def grow_hidden(rect: Rect, min_extent: float, typical_extent: float) -> Rect:
    """Extend an axis shorter than ``min_extent`` that has an open edge to ``typical_extent``,
    on the open side (both sides equally when both are open): the part of the face hidden
    under the occluder. A size prior; the face's visible part stays inside the result."""
    centre, extent = rect.centre.copy(), rect.extent.copy()
    axes = (rect.e1, rect.e2)
    for k in (0, 1):
        lo_open, hi_open = bool(rect.open_edges[k, 0]), bool(rect.open_edges[k, 1])
        if extent[k] >= min_extent or not (lo_open or hi_open):
            continue
        grow = typical_extent - extent[k]
        shift = 0.0 if lo_open == hi_open else (grow / 2 if hi_open else -grow / 2)
        centre += shift * axes[k]
        extent[k] = typical_extent
    return Rect(centre, rect.e1, rect.e2, rect.n, extent, rect.open_edges)

"""Group surfaces into cuboid candidates and fit each an oriented box and an AABB.

From an overhead camera a cuboid shows its *cap* (the face whose normal is within
``cap_tilt_deg`` of the table normal ``n_t``) and, off-axis, one or two *side* faces. Every cap
is one object; a side face joins the cap it meets at the cap's edge (adjacent in the image,
roughly perpendicular, its top edge within ``edge_tol`` of the cap plane), so a box stacked on
another never takes the lower box's sides. Caps of touching, coplanar boxes merge; a cap longer
than ``split_extent`` is cut into equal parts along that axis.

Fit (frames: base; heights are signed distances above the table plane):
    * footprint: the cap rectangle ``(e1, e2, n)``, extents ``L, W`` with sub-pixel edges and
      occlusion flags (`twin.perception.footprint.fit_rect`);
    * support ``s``: the highest surface in a ring of ``ring_px`` grid cells around the cap that
      is a cap at least ``min_drop`` lower, or the table (s = 0) — what the box stands on when
      it is visible next to it;
    * height ``H``: the box's lowest corner rests on the support,
      ``h(c) − L/2·|e1·n_t| − W/2·|e2·n_t| − H·(n·n_t) = s``; the box's own side faces reach
      at least ``H`` below the cap plane, so ``H ≥ max over sides of −min((p − c)·n)``;
    * oriented box: centre ``c − n·H/2``, axes ``(e1, e2, n)``, size ``(L, W, H)``; the AABB is
      the axis-aligned hull of its 8 corners (the paper's box, yaw 0).

Size prior (``extent_prior = (lo, hi)``, default the scenarios' 70–90 mm cuboid sides; ``None``
turns it off and leaves pure geometry): a cap axis shorter than ``lo`` with an edge hidden
under something higher grows to ``(lo + hi) / 2`` (`grow_hidden`); a height above ``hi`` means
boxes hidden below, ``H ← H / round(H / ((lo + hi) / 2))``; then ``H`` is clipped to
``[lo, hi]``. It encodes what is known about the objects, not about any scene or seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from twin.geometry.box import Box
from twin.perception.footprint import Rect, fit_rect, grow_hidden, planes_of

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
_CUBE = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T


@dataclass(frozen=True)
class BoxFitParams:
    cap_tilt_deg: float = 50.0
    side_min_angle_deg: float = 60.0
    edge_tol: float = 0.012
    ring_px: int = 3
    min_drop: float = 0.03
    min_height: float = 0.01
    occ_tol: float = 0.005
    extent_prior: tuple[float, float] | None = (0.07, 0.09)
    split_extent: float | None = 0.115
    min_cap_points: int = 30
    duplicate_m: float | None = 0.045  # < half the smallest cuboid side (70 mm)


def _adjacent_pairs(labels: IntArray, reach: int = 2) -> list[tuple[int, int]]:
    """Ordered pairs of distinct labels within ``reach`` cells along a row or column."""
    k = int(labels.max()) + 1
    codes = []
    h, w = labels.shape
    for d in range(1, reach + 1):
        for a, b in ((labels[:, :w - d], labels[:, d:]), (labels[:h - d], labels[d:])):
            m = (a >= 0) & (b >= 0) & (a != b)
            codes += [a[m] * k + b[m], b[m] * k + a[m]]
    u = np.unique(np.concatenate(codes)) if codes else np.zeros(0, dtype=np.int64)
    return [(int(x) // k, int(x) % k) for x in u]


def _quat(R: FloatArray) -> FloatArray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, R.ravel())
    return q


def fit_boxes(points: FloatArray, scene_points: FloatArray, rays: FloatArray, origin: FloatArray,
              labels: IntArray, height: FloatArray, is_table: NDArray[np.bool_],
              plane: FloatArray, pitch: FloatArray, params: BoxFitParams
              ) -> tuple[list[Box], list[Box], IntArray]:
    """Oriented boxes, AABBs and the object label of every grid point (-1: none).

    All grids are (H, W[, 3]): ``points`` object points (NaN elsewhere), ``scene_points`` every
    point the camera sees in the workspace (table included), ``rays`` the view ray of each cell
    from the camera centre ``origin``, ``labels`` the surfaces, ``height`` the signed height
    above the table ``plane``, ``is_table`` the table points, ``pitch`` the metric grid spacing.
    """
    n_t = plane[:3]
    n_surf = int(labels.max()) + 1 if labels.size else 0
    flat = labels.ravel()
    order = np.argsort(flat, kind="stable")
    starts = np.searchsorted(flat[order], np.arange(n_surf + 1))
    members = [order[starts[k]:starts[k + 1]] for k in range(n_surf)]
    pts, hflat = points.reshape(-1, 3), height.ravel()
    planes = planes_of(pts, flat, n_surf, n_t) if n_surf else []
    cap = np.array([n @ n_t >= np.cos(np.deg2rad(params.cap_tilt_deg)) for _, n in planes], bool)
    side_of: dict[int, tuple[int, float]] = {}
    for s, c in _adjacent_pairs(labels) if n_surf else []:
        if cap[s] or not cap[c]:
            continue
        cc, nc = planes[c]
        if abs(planes[s][1] @ nc) > np.cos(np.deg2rad(params.side_min_angle_deg)):
            continue
        gap = abs(float(np.max((pts[members[s]] - cc) @ nc)))
        if gap < params.edge_tol and gap < side_of.get(s, (0, np.inf))[1]:
            side_of[s] = (c, gap)
    h_grid, w_grid = labels.shape
    cap_height = {int(c): float(np.median(hflat[members[c]])) for c in np.flatnonzero(cap)}
    cands: list[tuple[FloatArray, Box, Box, IntArray]] = []
    r = params.ring_px
    for c in (int(x) for x in np.flatnonzero(cap)):
        m = members[c]
        if len(m) < params.min_cap_points:
            continue
        sides = [s for s, (cc, _) in side_of.items() if cc == c]
        # The ring of cells around the cap, in the cap's bounding window.
        vs, us = np.unravel_index(m, (h_grid, w_grid))
        v0, v1 = max(vs.min() - r, 0), min(vs.max() + r + 1, h_grid)
        u0, u1 = max(us.min() - r, 0), min(us.max() + r + 1, w_grid)
        win = (slice(v0, v1), slice(u0, u1))
        mine = labels[win] == c
        ring = ndimage.maximum_filter(mine, size=2 * r + 1) & ~mine
        ring_lab, ring_h = labels[win][ring], height[win][ring]
        support = [0.0] if np.any(is_table[win][ring]) else []
        low_cap = (ring_lab >= 0) & (ring_h < cap_height[c] - params.min_drop)
        low_cap[low_cap] = cap[ring_lab[low_cap]]
        s_h = max(support + list(ring_h[low_cap]), default=0.0)
        c0, n_c = planes[c]
        px = float(np.median(pitch.ravel()[m]))
        h_side = max((-float(np.min((pts[members[s]] - c0) @ n_c)) + px / 2 for s in sides),
                     default=0.0)
        ring_rays, ring_pts = rays[win][ring], scene_points[win][ring]
        whole = fit_rect(pts[m], n_c, ring_rays, ring_pts, origin, px, params.occ_tol)
        for part in _split(pts[m], whole, params.split_extent):
            rect = whole if part is None else fit_rect(part, n_c, ring_rays, ring_pts, origin,
                                                       px, params.occ_tol)
            if params.extent_prior is not None:
                lo, hi = params.extent_prior
                rect = grow_hidden(rect, lo, (lo + hi) / 2)
            box, aabb = _box(rect, plane, s_h, h_side, params)
            cands.append((box.pos, box, aabb, np.concatenate([m, *[members[s] for s in sides]])))
    keep = _unique(cands, params.duplicate_m)
    order_k = sorted(keep, key=lambda k: (round(float(cands[k][0][0]), 4),
                                          round(float(cands[k][0][1]), 4)))
    obj = np.full(h_grid * w_grid, -1, dtype=np.int64)
    boxes, aabbs = [], []
    for new, k in enumerate(order_k):
        _, box, aabb, idx = cands[k]
        box.name = aabb.name = f"det_{new:02d}"
        boxes.append(box)
        aabbs.append(aabb)
        obj[idx] = new
    return boxes, aabbs, obj.reshape(h_grid, w_grid)


def _unique(cands: list[tuple[FloatArray, Box, Box, IntArray]], dist: float | None) -> list[int]:
    """Indices of the candidates left after dropping duplicates: a box tilted so that two of its
    faces pass as caps yields two candidates with nearly the same centre; the one with more
    points (cap and sides) stays. ``None`` keeps all."""
    if dist is None:
        return list(range(len(cands)))
    kept: list[int] = []
    for k in sorted(range(len(cands)), key=lambda k: -len(cands[k][3])):
        if all(np.linalg.norm(cands[k][0] - cands[j][0]) >= dist for j in kept):
            kept.append(k)
    return kept


def _split(p: FloatArray, rect: Rect, split_extent: float | None) -> list[FloatArray | None]:
    """Cut a cap whose rectangle is longer than ``split_extent`` into equal parts along its
    axes (touching coplanar boxes); ``[None]`` when it stays whole."""
    if split_extent is None:
        return [None]
    k = np.ceil(rect.extent / split_extent - 1e-9).astype(int).clip(1)
    if k[0] * k[1] == 1:
        return [None]
    local = (p - rect.centre) @ np.stack([rect.e1, rect.e2], 1) / rect.extent + 0.5
    i = np.clip((local[:, 0] * k[0]).astype(int), 0, k[0] - 1)
    j = np.clip((local[:, 1] * k[1]).astype(int), 0, k[1] - 1)
    cell = i * k[1] + j
    return [p[cell == q] for q in range(k[0] * k[1]) if np.count_nonzero(cell == q) >= 3]


def _box(rect: Rect, plane: FloatArray, support: float, h_side: float,
         params: BoxFitParams) -> tuple[Box, Box]:
    n_t = plane[:3]
    e1, e2, n = rect.e1, rect.e2, rect.n
    L, W = rect.extent
    if abs(e2[0]) > abs(e1[0]):  # canonical: e1 is the axis closer to base x, pointing +x
        e1, e2, L, W = e2, -e1, W, L
    if e1[0] < 0:
        e1, e2 = -e1, -e2
    h_c = float(rect.centre @ n_t + plane[3])
    H = (h_c - L / 2 * abs(e1 @ n_t) - W / 2 * abs(e2 @ n_t) - support) / max(n @ n_t, 1e-3)
    H = max(H, h_side)
    if params.extent_prior is not None:
        lo, hi = params.extent_prior
        if H > hi:
            H /= max(1, round(H / ((lo + hi) / 2)))
        H = float(np.clip(H, lo, hi))
    H = max(H, params.min_height)
    R = np.stack([e1, e2, n], 1)
    pos = rect.centre - n * H / 2
    size = np.array([L, W, H])
    corners = pos + (_CUBE * size / 2) @ R.T
    lo_c, hi_c = corners.min(axis=0), corners.max(axis=0)
    return Box("det", pos, size, _quat(R)), Box("det", (lo_c + hi_c) / 2, hi_c - lo_c)

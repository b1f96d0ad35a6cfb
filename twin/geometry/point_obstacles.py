"""Obstacles known only as surface points, tested against oriented boxes (pure numpy + scipy).

Points (P, 3) are in the base frame (m): a perceived cloud, or the surface samples of a mesh
neighbour (`twin.sim.mesh_surface`). A KD-tree over them picks, for each box, the points within
its circumscribed sphere; only those are transformed into the box frame (x_local = Rᵀ(p − c)) and
tested (|x_local| ≤ h). A box counts as meeting the obstacles when at least ``keep`` points lie
inside it (a few stray points decide nothing). Three questions are answered per box, batched:

* `retreat`: how far back along the box's own −z the box must move to clear the ``keep``-th
  deepest point (a finger that would land on something backs up along its approach);
* `hits`: whether ``keep`` points lie inside, deeper than ``depth`` (points on a face after a
  `retreat`, or a millimetre off it after re-planning, do not count);
* `gap`: the distance from the box to the nearest point outside it, up to ``cap`` (a lower bound
  of the clearance: Euclidean distance to the box of each candidate point).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from twin.geometry.obb import OBB

Spheres = tuple[np.ndarray, np.ndarray]  # centres (B, 3) and radii (B,) of boxes' circumscribed spheres


def spheres_of(boxes: list[OBB]) -> Spheres:
    """The circumscribed spheres of ``boxes``: centres (B, 3) and radii |h| (B,), m."""
    return np.array([b.centre for b in boxes]), np.linalg.norm(np.array([b.half for b in boxes]), axis=1)


class PointObstacles:
    """Points (base frame, m) with a KD-tree; see the module docstring."""

    def __init__(self, points: np.ndarray, keep: int = 3, depth: float = 0.001) -> None:
        self.points = np.asarray(points, float).reshape(-1, 3)
        self.keep, self.depth = keep, depth
        self.tree = cKDTree(self.points) if len(self.points) else None

    def __len__(self) -> int:
        return len(self.points)

    def near(self, boxes: list[OBB], grow: float = 0.0, spheres: Spheres | None = None) -> list[list[int]]:
        """Per box: the indices of the points within its circumscribed sphere (grown by ``grow``);
        ``spheres``: those spheres already computed (`spheres_of`), when many obstacles meet the
        same boxes."""
        if self.tree is None or not boxes:
            return [[] for _ in boxes]
        centres, radii = spheres if spheres is not None else spheres_of(boxes)
        return list(self.tree.query_ball_point(centres, radii + grow))

    def local(self, b: OBB, idx: list[int]) -> np.ndarray:
        """The points ``idx`` in the frame of box ``b``."""
        return (self.points[idx] - b.centre) @ b.R

    def retreat(self, boxes: list[OBB]) -> np.ndarray:
        """Per box: the move (m) back along its −z that clears the ``keep``-th deepest point."""
        out = np.zeros(len(boxes))
        for i, (b, idx) in enumerate(zip(boxes, self.near(boxes), strict=True)):
            if len(idx) < self.keep:
                continue
            local = self.local(b, idx)
            inside = np.all(np.abs(local) <= b.half, axis=1)
            if inside.sum() >= self.keep:
                out[i] = np.sort(b.half[2] - local[inside, 2])[-self.keep]
        return out

    def hits(self, boxes: list[OBB], spheres: Spheres | None = None) -> np.ndarray:
        """Per box: at least ``keep`` points inside it (bool)."""
        out = np.zeros(len(boxes), bool)
        for i, (b, idx) in enumerate(zip(boxes, self.near(boxes, spheres=spheres), strict=True)):
            if len(idx) >= self.keep:
                inner = np.all(np.abs(self.local(b, idx)) < b.half - self.depth, axis=1)
                out[i] = int(inner.sum()) >= self.keep
        return out

    def gap(self, boxes: list[OBB], cap: float, spheres: Spheres | None = None) -> np.ndarray:
        """Per box: distance (m) to the nearest point outside it, at most ``cap``."""
        out = np.full(len(boxes), cap)
        for i, (b, idx) in enumerate(zip(boxes, self.near(boxes, cap, spheres), strict=True)):
            if idx:
                d = np.linalg.norm(np.maximum(np.abs(self.local(b, idx)) - b.half, 0.0), axis=1)
                outside = d[d > 0]
                if outside.size:
                    out[i] = min(cap, float(outside.min()))
        return out

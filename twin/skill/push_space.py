"""The pile as a push meets it: boxes for cuboids, surface points for mesh objects (pure numpy).

`twin.skill.push.plan_push` asks three questions of the pile (base frame, m):

* what rests on an object, what it carries (`PushSpace.bears`: the centre of mass of what rests
  on it lies over its footprint) and what it rests on (`PushSpace.loaded`, `PushSpace.supports`): the
  box test of `twin.skill.grasp_rank.resting` among cuboids; with a mesh object on either side,
  its surface (`twin.skill.mesh_support.resting_on`), since a mesh object's box is a loose
  bound of its shape (a hammer's box is mostly air) and calls a neighbour beside its handle
  "covered";
* whether the closed fingers' descent column and sweep meet anything (`PushSpace.meets`): boxes
  by `twin.geometry.obb.penetration`, mesh objects by their surface samples
  (`twin.geometry.point_obstacles.PointObstacles.hits`: ``keep`` samples inside);
* how deep the shoved object's displaced shape goes into each other object (`PushSpace.landing`):
  box into box by penetration; a box into a mesh object, or a mesh object into a box, by the
  deepest sample inside the box, d = max over inside samples of min(h − |x_local|) (the shortest
  way out); mesh into mesh by the samples of one behind the other's surface, d = max(−(q − p)·n)
  over samples q of the neighbour whose nearest sample p of the shoved object (outward normal n)
  lies within ``reach_m`` (a local signed distance, which holds for the convex patches the 6 mm
  samples resolve).

A pile of cuboids only gives the answers the box tests gave before (the same arithmetic).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.spatial import cKDTree

from twin.geometry.box import Box
from twin.geometry.obb import OBB, box_obb, penetration, stack
from twin.geometry.point_obstacles import PointObstacles
from twin.geometry.transforms import quat_to_matrix
from twin.skill.grasp_rank import resting
from twin.skill.mesh_support import as_cuboid, resting_on, surface

NEAR_M = 0.3  # m, centre to centre: farther objects neither carry nor rest on each other


def _shape(b: Box) -> tuple[np.ndarray, np.ndarray | None]:
    """Surface samples (P, 3) and outward normals (P, 3) or None of ``b``, base frame."""
    N = np.asarray(b.normals, float) @ quat_to_matrix(b.quat).T if b.normals is not None else None
    return surface(b), N


def _depth_in_box(points: np.ndarray, b: OBB) -> float:
    """Deepest of ``points`` (base frame) inside box ``b``: min(h − |x_local|) over the axes (m;
    0 when none is inside)."""
    local = (points - b.centre) @ b.R
    d = np.min(b.half - np.abs(local), axis=1)
    return float(max(d.max(initial=0.0), 0.0))


class PushSpace:
    """``boxes``' shapes for push planning (module docstring). ``reach_m``: how near a sample
    must lie to the other surface to count in the mesh-into-mesh depth."""

    def __init__(self, boxes: list[Box], reach_m: float = 0.02) -> None:
        self.boxes = [as_cuboid(b) for b in boxes]  # a box-like mesh (a foam brick) is the cuboid it is
        self.index = {b.name: i for i, b in enumerate(self.boxes)}
        self.obbs = {b.name: box_obb(b) for b in self.boxes}
        self.reach_m = reach_m
        self.meshy = any(b.points is not None for b in self.boxes)
        # [i, j]: j rests on i — the box test, for piles of cuboids only (a meshy pile asks the surfaces)
        self._rests = resting(self.boxes) if not self.meshy else np.zeros((0, 0), bool)
        self._solid = [b.name for b in self.boxes if b.points is None]
        self._solid_obbs = stack([self.obbs[n] for n in self._solid]) if self._solid else None
        self._surface: dict[str, tuple[np.ndarray, np.ndarray | None]] = {}
        self._points: dict[str, PointObstacles] = {}
        self._on: dict[str, list[str]] = {}
        self._bears: dict[str, bool] = {}

    def is_mesh(self, name: str) -> bool:
        return self.boxes[self.index[name]].points is not None

    def shape(self, name: str) -> tuple[np.ndarray, np.ndarray | None]:
        """Surface samples (P, 3) and outward normals (P, 3) or None, base frame, of ``name``."""
        if name not in self._surface:
            self._surface[name] = _shape(self.boxes[self.index[name]])
        return self._surface[name]

    def points(self, name: str) -> PointObstacles:
        if name not in self._points:
            self._points[name] = PointObstacles(self.shape(name)[0], keep=3, depth=0.001)
        return self._points[name]

    def _resting_on(self, name: str) -> list[str]:
        """Names resting on ``name`` (surface test; meshy piles only)."""
        if name not in self._on:
            b = self.boxes[self.index[name]]
            c = np.asarray(b.pos, float)
            near = [o for o in self.boxes if o.name != name and np.linalg.norm(np.asarray(o.pos) - c) < NEAR_M]
            self._on[name] = resting_on(b, near)
        return self._on[name]

    def loaded(self, name: str) -> bool:
        """Something rests on ``name``."""
        if self.meshy:
            return bool(self._resting_on(name))
        return bool(self._rests[self.index[name]].any())

    def bears(self, name: str) -> bool:
        """Something rests on ``name`` with its centre of mass over ``name``'s footprint
        (`twin.skill.mesh_support.resting_on`, ``bearing``): it carries that object, where one
        that only touches it with an end is held by its other supports. A pile of cuboids: the
        box test, as `loaded`."""
        if not self.meshy:
            return self.loaded(name)
        if name not in self._bears:  # asked once per pusher and per push's landing: cached like `_resting_on`
            on = [o for o in self.boxes if o.name in self._resting_on(name)]
            self._bears[name] = bool(on) and bool(resting_on(self.boxes[self.index[name]], on, bearing=True))
        return self._bears[name]

    def supports(self, name: str) -> set[str]:
        """The objects ``name`` rests on."""
        if self.meshy:  # only objects lower and within `_resting_on`'s radius can carry it
            c = np.asarray(self.boxes[self.index[name]].pos, float)
            below = [o for o in self.boxes if o.name != name and float(o.pos[2]) < c[2]
                     and np.linalg.norm(np.asarray(o.pos) - c) < NEAR_M]
            return {o.name for o in below if name in self._resting_on(o.name)}
        return {self.boxes[i].name for i in np.flatnonzero(self._rests[:, self.index[name]])}

    def meets(self, parts: list[OBB], skip: str | None = None) -> bool:
        """Some box in ``parts`` meets an object other than ``skip``."""
        if self._solid_obbs is not None:
            pen = penetration(stack(parts), self._solid_obbs)
            if np.any(pen[:, [k for k, n in enumerate(self._solid) if n != skip]] > 0):
                return True
        c = np.array([q.centre for q in parts])
        lo, hi = c.min(axis=0), c.max(axis=0)  # the parts' centres span [lo, hi]; each reaches `reach` from its centre
        reach = max(float(np.linalg.norm(q.half)) for q in parts)
        for b in self.boxes:  # a mesh object whose bounding sphere misses the parts' box is skipped
            if b.points is None or b.name == skip:
                continue
            r = 0.5 * float(np.linalg.norm(b.size)) + reach
            if np.any(np.asarray(b.pos) < lo - r) or np.any(np.asarray(b.pos) > hi + r):
                continue
            if self.points(b.name).hits(parts).any():
                return True
        return False

    def landing(self, moved: Box, others: list[str]) -> np.ndarray:
        """Depth (m, >= 0) of ``moved`` (an object of the pile, displaced; a mesh object only
        translated, as a push moves it) into each of ``others``."""
        base = self.boxes[self.index[moved.name]]
        moved = replace(base, pos=np.asarray(moved.pos, float), quat=np.asarray(moved.quat, float))
        mo = box_obb(moved)
        out = np.zeros(len(others))
        solid = [i for i, n in enumerate(others) if not self.is_mesh(n)]
        if base.points is None:
            if solid:
                pen = penetration(stack([mo]), stack([self.obbs[others[i]] for i in solid]))[0]
                out[solid] = np.maximum(pen, 0.0)
            for i, n in enumerate(others):
                if self.is_mesh(n):
                    out[i] = _depth_in_box(self.shape(n)[0], mo)
            return out
        P, N = _shape(moved)
        tree = cKDTree(P)
        for i, n in enumerate(others):
            if not self.is_mesh(n):
                out[i] = _depth_in_box(P, self.obbs[n])
                continue
            Q = self.shape(n)[0]
            if N is None:
                out[i] = _depth_in_box(Q, mo)
                continue
            dist, j = tree.query(Q, distance_upper_bound=self.reach_m)
            ok = np.isfinite(dist)
            if ok.any():
                s = np.einsum("ij,ij->i", Q[ok] - P[j[ok]], N[j[ok]])
                out[i] = float(max(-s.min(), 0.0))
        return out

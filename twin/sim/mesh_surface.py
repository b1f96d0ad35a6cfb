"""The outer surface of an object made of convex pieces: sampled points, their normals, its COM.

Frames: everything in the object frame (m). For each convex hull (`twin.sim.compose.MeshPart`),
every facet (triangle of its ``scipy.spatial.ConvexHull``, outward unit normal n from the hull's
plane equations) is sampled on a barycentric grid whose edge spacing is at most ``spacing``.
A sample lying more than ``inside`` inside another hull of the same object is not on the outer
surface (two pieces overlap there) and is dropped: what remains is what a finger can touch. The
centre of mass of a uniform-density object is the volume-weighted mean of the hulls' centroids,

    c = Σ_i V_i c_i / Σ_i V_i,   c_i = Σ_t V_t g_t / V_i  (tetrahedra t from the hull's mean vertex,
    g_t their centroids),

which is where MuJoCo puts it for the same hulls at one density.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.spatial import ConvexHull

from twin.sim.compose import MeshPart


def _facets(v: np.ndarray) -> tuple[np.ndarray, np.ndarray, ConvexHull]:
    hull = ConvexHull(v)
    return v[hull.simplices], hull.equations[:, :3], hull


def _sample(tri: np.ndarray, spacing: float) -> np.ndarray:
    """Grid points of a triangle: ``spacing`` apart along its longest edge AB and across it
    towards C (so a sliver gets as few points as its area needs): A + a(B − A) + b(C − A),
    a = i/k1, b = j/k2, a + b ≤ 1."""
    edges = np.linalg.norm(tri - np.roll(tri, -1, axis=0), axis=1)  # |AB|, |BC|, |CA| for rolled starts
    r = int(np.argmax(edges))
    A, B, C = tri[r], tri[(r + 1) % 3], tri[(r + 2) % 3]
    base = float(edges[r])
    height = float(np.linalg.norm(np.cross(B - A, C - A))) / max(base, 1e-12)
    k1, k2 = max(1, int(np.ceil(base / spacing))), max(1, int(np.ceil(height / spacing)))
    a, b = np.meshgrid(np.arange(k1 + 1) / k1, np.arange(k2 + 1) / k2, indexing="ij")
    m = a + b <= 1.0 + 1e-9
    return A + a[m][:, None] * (B - A) + b[m][:, None] * (C - A)


def outer_surface(hulls: tuple[MeshPart, ...], spacing: float = 0.006,
                  inside: float = 0.001) -> tuple[np.ndarray, np.ndarray]:
    """Points (P, 3) on the outer surface of the union of ``hulls`` and their outward unit
    normals (P, 3), object frame (module docstring); deterministic."""
    pts, nrm, owner = [], [], []
    equations = []
    for h, part in enumerate(hulls):
        tris, normals, hull = _facets(np.asarray(part.vertices, float))
        equations.append(hull.equations)
        for tri, n in zip(tris, normals, strict=True):
            s = _sample(tri, spacing)
            pts.append(s)
            nrm.append(np.broadcast_to(n, s.shape))
            owner.append(np.full(len(s), h))
    P, N, O = np.vstack(pts), np.vstack(nrm), np.concatenate(owner)
    keep = np.ones(len(P), bool)
    for h, eq in enumerate(equations):
        if len(hulls) == 1:
            break
        inner = np.all(P @ eq[:, :3].T + eq[:, 3] < -inside, axis=1) & (O != h)
        keep &= ~inner
    P, N = P[keep], N[keep]
    _, first = np.unique(np.round(P, 5), axis=0, return_index=True)
    first.sort()
    return P[first], N[first]


def centre_of_mass(hulls: tuple[MeshPart, ...]) -> np.ndarray:
    """COM (3,) of the hulls at uniform density, object frame (module docstring)."""
    total, moment = 0.0, np.zeros(3)
    for part in hulls:
        v = np.asarray(part.vertices, float)
        tris, _, _ = _facets(v)
        o = v.mean(axis=0)
        vol = np.abs(np.einsum("ij,ij->i", tris[:, 0] - o, np.cross(tris[:, 1] - o, tris[:, 2] - o))) / 6.0
        g = (tris.sum(axis=1) + o) / 4.0
        total += float(vol.sum())
        moment += vol @ g
    return moment / total


@functools.lru_cache(maxsize=256)
def _cached(key: tuple[tuple[str, bytes], ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    parts = tuple(MeshPart(n, np.frombuffer(b).reshape(-1, 3)) for n, b in key)
    points, normals = outer_surface(parts)
    return points, normals, centre_of_mass(parts)


def shape_of(hulls: tuple[MeshPart, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points, normals, COM) of an object's hulls, cached per hull set (object frame, m)."""
    return _cached(tuple((m.name, np.ascontiguousarray(m.vertices, float).tobytes()) for m in hulls))

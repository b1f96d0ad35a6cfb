"""What holds what up in a pile, from boxes alone: the support graph and the room beside each
object (pure numpy; the `extended` feature set of `twin.rl.features`).

Support: box j *rests on* box i when j lies higher and overlaps the column over 90 % of i's
footprint (`twin.skill.grasp_rank.resting`) and j's lowest point is within 15 mm of i's highest (they
touch). From that relation, per object i:

    on_top        how many boxes rest on i directly
    load_above    volume (m³; ∝ mass at one density) of every box resting on i, directly or not
    overlap_above share of i's footprint under the boxes resting on it (sum, capped at 1; on a
                  6 × 6 grid of i's top face, against each one's outline seen from above)
    rests_on      how many boxes i rests on (0: on the table)
    layer         contact-graph depth: 0 on the table, else 1 + the highest layer i rests on

Neighbourhood, per object i:

    above_nbrs    top of i minus the highest top of the other boxes within 0.15 m horizontally
                  (m; > 0 when i sticks out of the pile around it)
    pinch_room    for the better of i's two horizontal axes, the smaller of the gaps beyond its
                  two faces to the nearest box in front of them (capped at 0.05 m): room for the
                  fingers of a pinch

All deterministic and permutation-equivariant (every quantity is a function of a box and the
set of the others).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from twin.geometry.box import Box
from twin.geometry.transforms import quat_to_matrix

SUPPORT_NAMES: tuple[str, ...] = ("on_top", "load_above", "overlap_above", "rests_on", "layer", "above_nbrs",
                                  "pinch_room")
NEIGHBOUR_RADIUS = 0.15  # m
CONTACT_GAP = 0.015  # m between a box's bottom and the top of what it rests on
ROOM_CAP = 0.05  # m


def _top(R: np.ndarray, c: np.ndarray, half: np.ndarray) -> float:
    return float(c[2] + np.sum(half * np.abs(R[2, :])))


def _corners(R: np.ndarray, c: np.ndarray, half: np.ndarray) -> np.ndarray:
    signs = np.array([[a, b, d] for a in (-1, 1) for b in (-1, 1) for d in (-1, 1)], float)
    return c + (signs * half) @ R.T


def _footprint_share(under: tuple[np.ndarray, np.ndarray, np.ndarray], over: tuple[np.ndarray, np.ndarray, np.ndarray],
                     n: int = 6) -> float:
    """Share of ``under``'s top face (an n × n grid of it, seen from above) lying under ``over``:
    inside the convex hull of ``over``'s eight corners projected on the table plane."""
    from scipy.spatial import ConvexHull

    Ru, cu, hu = under
    up = int(np.argmax(np.abs(Ru[2, :])))
    k = [j for j in range(3) if j != up]
    g = np.linspace(-1 + 1 / n, 1 - 1 / n, n)
    a, b = np.meshgrid(g * hu[k[0]], g * hu[k[1]])
    pts = cu[:2] + a.reshape(-1, 1) * Ru[:2, k[0]] + b.reshape(-1, 1) * Ru[:2, k[1]]
    hull = ConvexHull(_corners(*over)[:, :2])
    inside = np.all(pts @ hull.equations[:, :2].T + hull.equations[:, 2] <= 1e-9, axis=1)
    return float(inside.mean())


def _face_gaps(i: int, R: np.ndarray, c: np.ndarray, h: np.ndarray) -> float:
    """The pinch room of box i (see the module docstring); R (n, 3, 3), c, h (n, 3)."""
    up = int(np.argmax(np.abs(R[i][2, :])))
    others = np.array([j for j in range(len(c)) if j != i], int)
    if len(others) == 0:
        return ROOM_CAP
    rel = c[others] - c[i]
    Ro, ho = R[others], h[others]
    rz = np.sum(ho * np.abs(Ro[:, 2, :]), axis=1)
    low, high = c[i][2] - float(np.sum(h[i] * np.abs(R[i][2, :]))), _top(R[i], c[i], h[i])
    level = (c[others, 2] + rz >= low + CONTACT_GAP) & (c[others, 2] - rz <= high - CONTACT_GAP)  # beside, not on
    best = 0.0
    for k in (j for j in range(3) if j != up):
        d = R[i][:, k].copy()
        d[2] = 0.0
        if np.linalg.norm(d) < 1e-6:
            continue
        d /= np.linalg.norm(d)
        e = np.cross([0.0, 0.0, 1.0], d)
        reach = float(np.sum(h[i] * np.abs(R[i].T @ d)))
        side = float(np.sum(h[i] * np.abs(R[i].T @ e)))
        rd = np.sum(ho * np.abs(np.einsum("nji,j->ni", Ro, d)), axis=1)
        re = np.sum(ho * np.abs(np.einsum("nji,j->ni", Ro, e)), axis=1)
        facing = level & (np.abs(rel @ e) <= side + re)
        gaps = []
        for sign in (1.0, -1.0):
            ahead = facing & (sign * (rel @ d) > 0)
            g = np.maximum(sign * (rel @ d) - reach - rd, 0.0)[ahead]
            gaps.append(min(float(g.min()), ROOM_CAP) if g.size else ROOM_CAP)
        best = max(best, min(gaps))
    return best


def support_features(boxes: Sequence[Box]) -> np.ndarray:
    """(n, len(SUPPORT_NAMES)) un-normalised rows, in the order of ``boxes``."""
    from twin.skill.grasp_rank import resting

    n = len(boxes)
    out = np.zeros((n, len(SUPPORT_NAMES)))
    if n == 0:
        return out
    R = np.array([quat_to_matrix(b.quat) for b in boxes])
    c = np.array([np.asarray(b.pos, float) for b in boxes])
    h = np.array([0.5 * np.asarray(b.size, float) for b in boxes])
    vol = np.prod(2 * h, axis=1)
    tops = np.array([_top(R[i], c[i], h[i]) for i in range(n)])
    bottoms = np.array([c[i][2] - float(np.sum(h[i] * np.abs(R[i][2, :]))) for i in range(n)])
    # [i, j]: j rests on i — above it over its footprint, its bottom on (within 15 mm of) i's top
    rests = resting(list(boxes)) & (bottoms[None, :] - tops[:, None] < CONTACT_GAP)
    out[:, 0] = rests.sum(axis=1)
    out[:, 3] = rests.sum(axis=0)
    above = rests.copy()  # transitive closure: everything above i
    for _ in range(n):
        grown = above | (above.astype(int) @ rests.astype(int) > 0)
        if np.array_equal(grown, above):
            break
        above = grown
    out[:, 1] = above.astype(float) @ vol
    for i in range(n):
        share = sum(_footprint_share((R[i], c[i], h[i]), (R[j], c[j], h[j])) for j in np.flatnonzero(rests[i]))
        out[i, 2] = min(share, 1.0)
    layer = np.zeros(n)
    for _ in range(n):  # longest support chain down to the table
        new = np.array([1 + max(layer[np.flatnonzero(rests[:, i])]) if rests[:, i].any() else 0 for i in range(n)])
        if np.array_equal(new, layer):
            break
        layer = new
    out[:, 4] = layer
    dist = np.linalg.norm(c[:, None, :2] - c[None, :, :2], axis=-1)
    np.fill_diagonal(dist, np.inf)
    for i in range(n):
        near = dist[i] < NEIGHBOUR_RADIUS
        out[i, 5] = tops[i] - (tops[near].max() if near.any() else tops[i] - ROOM_CAP)
        out[i, 6] = _face_gaps(i, R, c, h)
    return out

"""Goal features: how each object stands to the target, from boxes alone (pure numpy).

The critic's state is goal-agnostic (the paper's); these per-object columns, relative to the
target slot ``t``, feed only the goal-conditioned exposure head (`policies.set_critic`). For
every valid object ``i`` (base frame, metres; each column in [0, 1]):

    is_target     1 for ``t`` itself
    covers        i lies above t and overlaps its footprint (`twin.skill.grasp.covering`)
    blocks        i is in the transitive closure of "covers t" (what rests on a cover covers too)
    side_0, side_1  i stands beside t, at t's height, within `PINCH_REACH` of a face normal to
                  t's narrower / wider horizontal axis (a pinch closing along that axis puts a
                  finger there; a cuboid of this project fits the opening along both)
    above         clip((bottom_i − top_t) / 0.1 + 0.5, 0, 1): how high i sits over t's top
    near          clip(1 − d_xy(i, t) / 0.3, 0, 1): horizontal closeness of the centres
    overlap       share of t's top face under i seen from above (`under_share`), for the blockers
    top_diff      clip((top_i − top_t) / 0.2 + 0.5, 0, 1): a taller neighbour meets the palm first

Permutation-equivariant in the other objects, deterministic.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from twin.geometry.box import Box

GOAL_NAMES: tuple[str, ...] = ("is_target", "covers", "blocks", "side_0", "side_1", "above", "near", "overlap",
                                "top_diff")
PINCH_REACH = 0.035  # m beyond a face: a finger's thickness and its opening margin


def _matrices(quats: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices of (n, 4) quaternions (w, x, y, z), normalised."""
    q = quats / np.linalg.norm(quats, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], 1)


def covers_matrix(c: np.ndarray, R: np.ndarray, h: np.ndarray, margin: float = 0.005) -> np.ndarray:
    """(n, n) bool, [i, j]: box j covers box i — lies higher and overlaps the column over i's
    footprint (the test of `twin.skill.grasp.covering`, batched in one separating-axis call)."""
    from twin.geometry.obb import OBB, column, penetration

    cols = [column(OBB(c[i], R[i], h[i] - margin), shrink=1.0) for i in range(len(c))]
    a = (np.array([o.centre for o in cols]), np.array([o.R for o in cols]), np.array([o.half for o in cols]))
    out = (penetration(a, (c, R, h)) > 0.0) & (c[None, :, 2] > c[:, None, 2])
    np.fill_diagonal(out, False)
    return out


def _horizontal_axes(Rt: np.ndarray, ht: np.ndarray) -> list[int]:
    """t's two horizontal box axes, the narrower first (the closing axis a pinch prefers)."""
    horiz = [k for k in range(3) if k != int(np.argmax(np.abs(Rt[2, :])))]
    return sorted(horiz, key=lambda j: (ht[j], j))


def _pinch_side(t: int, c: np.ndarray, R: np.ndarray, h: np.ndarray, top: np.ndarray, bot: np.ndarray,
                k: int) -> np.ndarray:
    """(n,) bool: boxes beside box ``t`` where a pinch of it closing along its axis ``k`` puts a
    finger (module docstring)."""
    Rt = R[t]
    a = Rt[:, k].copy()
    a[2] = 0.0
    if np.linalg.norm(a) < 1e-6:
        return np.zeros(len(c), bool)
    a /= np.linalg.norm(a)
    side = np.cross([0.0, 0.0, 1.0], a)
    rel = c - c[t]
    ro_a = np.sum(h * np.abs(np.einsum("nij,i->nj", R, a)), axis=1)
    ro_s = np.sum(h * np.abs(np.einsum("nij,i->nj", R, side)), axis=1)
    gap = np.abs(rel @ a) - ro_a[t] - ro_a
    level = (bot < top[t] - 0.01) & (top > bot[t] + 0.01)
    out = level & (gap < PINCH_REACH) & (np.abs(rel @ side) < ro_s[t] + ro_s)
    out[t] = False
    return out


def under_share(Rt: np.ndarray, ct: np.ndarray, ht: np.ndarray, Rj: np.ndarray, cj: np.ndarray, hj: np.ndarray,
                n: int = 6) -> float:
    """Share of box t's top face (an n × n grid of it) whose vertical line meets box j: the line
    p + s·z lies in j's slab k for s in an interval, j is hit where the three intervals meet."""
    up = int(np.argmax(np.abs(Rt[2, :])))
    k = [i for i in range(3) if i != up]
    g = np.linspace(-1 + 1 / n, 1 - 1 / n, n)
    a, b = np.meshgrid(g * ht[k[0]], g * ht[k[1]])
    pts = ct + a.reshape(-1, 1) * Rt[:, k[0]] + b.reshape(-1, 1) * Rt[:, k[1]]  # (n², 3)
    local = (pts - cj) @ Rj  # coordinates in j's frame; the line's direction there: Rjᵀ z
    d = Rj[2, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        lo = np.where(np.abs(d) > 1e-12, np.minimum((-hj - local) / d, (hj - local) / d),
                      np.where(np.abs(local) <= hj, -np.inf, np.inf))
        hi = np.where(np.abs(d) > 1e-12, np.maximum((-hj - local) / d, (hj - local) / d),
                      np.where(np.abs(local) <= hj, np.inf, -np.inf))
    return float(np.mean(lo.max(axis=1) <= hi.min(axis=1)))


def goal_features(boxes: Sequence[Box | None], target: int) -> np.ndarray:
    """(len(boxes), len(GOAL_NAMES)) float32; zero rows for empty slots (and for no target)."""
    n = len(boxes)
    out = np.zeros((n, len(GOAL_NAMES)), np.float32)
    if not 0 <= target < n or boxes[target] is None:
        return out
    present = [i for i, b in enumerate(boxes) if b is not None]
    bs: list[Box] = [b for b in boxes if b is not None]
    c = np.array([np.asarray(b.pos, float) for b in bs])
    h = 0.5 * np.array([np.asarray(b.size, float) for b in bs])
    R = _matrices(np.array([np.asarray(b.quat, float) for b in bs]))
    reach_z = np.sum(h * np.abs(R[:, 2, :]), axis=1)
    top, bot = c[:, 2] + reach_z, c[:, 2] - reach_z
    t = present.index(target)
    cov = covers_matrix(c, R, h)
    closure = cov[t].copy()
    frontier = list(np.flatnonzero(closure))
    while frontier:  # what rests on a cover covers too
        j = frontier.pop()
        new = cov[j] & ~closure
        new[t] = False
        closure |= new
        frontier += list(np.flatnonzero(new))
    axes = _horizontal_axes(R[t], h[t])
    sides = [_pinch_side(t, c, R, h, top, bot, k) for k in axes]
    d = np.linalg.norm(c[:, :2] - c[t, :2], axis=1)
    rows = np.zeros((len(bs), len(GOAL_NAMES)), np.float32)
    col = {name: k for k, name in enumerate(GOAL_NAMES)}
    rows[:, col["covers"]], rows[:, col["blocks"]] = cov[t], closure
    rows[:, col["side_0"]], rows[:, col["side_1"]] = sides[0], sides[1]
    rows[:, col["above"]] = np.clip((bot - top[t]) / 0.1 + 0.5, 0.0, 1.0)
    rows[:, col["near"]] = np.clip(1.0 - d / 0.3, 0.0, 1.0)
    rows[:, col["top_diff"]] = np.clip((top - top[t]) / 0.2 + 0.5, 0.0, 1.0)
    for j in np.flatnonzero(closure & (bot > top[t] - 0.01)):
        rows[j, col["overlap"]] = under_share(R[t], c[t], h[t], R[j], c[j], h[j])
    rows[t] = 0.0
    rows[t, 0] = 1.0
    out[present] = rows
    return out

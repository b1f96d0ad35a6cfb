"""Goal features: how each object stands to the target, from boxes alone (pure numpy).

The critic's state is goal-agnostic (the paper's); these per-object columns, relative to the
target slot ``t``, feed only the goal-conditioned exposure head (`policies.set_critic`). For
every valid object ``i`` (base frame, metres; each column in [0, 1]):

    is_target     1 for ``t`` itself
    covers        i lies above t and overlaps its footprint (`twin.skill.grasp.covering`)
    blocks        i is in the transitive closure of "covers t" (what rests on a cover covers too)
    pinch_side    i stands beside t, at t's height, within `PINCH_REACH` of one of the faces a pinch
                  of t would close on (its narrower horizontal axis): a finger needs that room
    above         clip((bottom_i − top_t) / 0.1 + 0.5, 0, 1): how high i sits over t's top
    near          clip(1 − d_xy(i, t) / 0.3, 0, 1): horizontal closeness of the centres
    overlap       share of t's top face under i seen from above (`twin.rl.support`)

Permutation-equivariant in the other objects, deterministic.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from twin.geometry.box import Box
from twin.geometry.transforms import quat_to_matrix

GOAL_NAMES: tuple[str, ...] = ("is_target", "covers", "blocks", "pinch_side", "above", "near", "overlap")
PINCH_REACH = 0.035  # m beyond a face: a finger's thickness and its opening margin


def _top_bottom(b: Box) -> tuple[float, float]:
    R = quat_to_matrix(b.quat)
    r = float(np.abs(R[2, :]) @ (0.5 * np.asarray(b.size, float)))
    return float(b.pos[2]) + r, float(b.pos[2]) - r


def _pinch_side(t: Box, o: Box) -> bool:
    """Whether ``o`` is beside ``t`` where a pinch's finger would go (see the module docstring)."""
    R = quat_to_matrix(t.quat)
    half = 0.5 * np.asarray(t.size, float)
    horiz = [k for k in range(3) if k != int(np.argmax(np.abs(R[2, :])))]
    k = min(horiz, key=lambda j: half[j])  # the closing axis: the narrower horizontal one
    a = R[:, k].copy()
    a[2] = 0.0
    if np.linalg.norm(a) < 1e-6:
        return False
    a /= np.linalg.norm(a)
    side = np.cross([0.0, 0.0, 1.0], a)
    w_side = float(np.abs(R.T @ side) @ half)
    Ro = quat_to_matrix(o.quat)
    ho = 0.5 * np.asarray(o.size, float)
    rel = np.asarray(o.pos, float) - np.asarray(t.pos, float)
    ro_a, ro_s = float(np.abs(Ro.T @ a) @ ho), float(np.abs(Ro.T @ side) @ ho)
    gap = abs(float(rel @ a)) - float(np.abs(R.T @ a) @ half) - ro_a
    t_top, t_bot = _top_bottom(t)
    o_top, o_bot = _top_bottom(o)
    level = o_bot < t_top - 0.01 and o_top > t_bot + 0.01
    return bool(level and gap < PINCH_REACH and abs(float(rel @ side)) < w_side + ro_s)


def goal_features(boxes: Sequence[Box | None], target: int) -> np.ndarray:
    """(len(boxes), len(GOAL_NAMES)) float32; zero rows for empty slots (and for no target)."""
    from twin.rl.support import _footprint_share
    from twin.skill.grasp import covering

    n = len(boxes)
    out = np.zeros((n, len(GOAL_NAMES)), np.float32)
    if not 0 <= target < n or boxes[target] is None:
        return out
    t = boxes[target]
    assert t is not None
    present = [i for i, b in enumerate(boxes) if b is not None]
    by_name = {boxes[i].name: i for i in present}  # type: ignore[union-attr]
    others: list[Box] = [b for i in present if i != target and (b := boxes[i]) is not None]
    direct = {by_name[nm] for nm in covering(t, others)}
    closure, frontier = set(direct), list(direct)
    while frontier:
        j = frontier.pop()
        bj = boxes[j]
        assert bj is not None
        for nm in covering(bj, [o for o in others if o is not None and o.name != bj.name]):
            if by_name[nm] not in closure:
                closure.add(by_name[nm])
                frontier.append(by_name[nm])
    t_top, _ = _top_bottom(t)
    Rt, ct, ht = quat_to_matrix(t.quat), np.asarray(t.pos, float), 0.5 * np.asarray(t.size, float)
    out[target, 0] = 1.0
    for i in present:
        if i == target:
            continue
        b = boxes[i]
        assert b is not None
        _, bot = _top_bottom(b)
        d = float(np.linalg.norm(np.asarray(b.pos[:2], float) - ct[:2]))
        share = _footprint_share((Rt, ct, ht), (quat_to_matrix(b.quat), np.asarray(b.pos, float),
                                                0.5 * np.asarray(b.size, float))) if i in closure or d < 0.15 else 0.0
        out[i] = (0.0, float(i in direct), float(i in closure), float(_pinch_side(t, b)),
                  float(np.clip((bot - t_top) / 0.1 + 0.5, 0.0, 1.0)), float(np.clip(1.0 - d / 0.3, 0.0, 1.0)),
                  float(share) if bot > t_top - 0.01 else 0.0)
    return out

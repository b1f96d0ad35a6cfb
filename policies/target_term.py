"""Does a planner's target term pick the removals that uncover the target? Measured on labels.

For every labelled state where the target is still in (and not graspable) and both kinds of
graspable objects exist — some whose removal lowers the target's occlusion (``progress > 0``,
measured by the twin, `twin.rl.labels`) and some that do not — a planner chooses among the
labelled (graspable) objects; a *hit* is a choice with ``progress > 0``. Per scenario: the hit
rate of each planner, beside ``chance`` (the expected hit rate of a uniform choice). Planners:

* ``paper`` — the ClutterNav score with the critic, ``minmax(Q) + minmax(|G|)`` (`policies.planner.plan`);
* ``influence`` — the integrated-gradient term alone, ``argmax |G|``;
* ``exposure`` — the exposure variant (`policies.planner.plan_exposure`), when the critic has the head;
* ``geometric`` — the occlusion heuristic (`policies.baselines.GeometricPolicy`) on the true boxes.

Ground truth throughout (labels are the twin's measurements); the boxes' yaw is recovered from
their quaternions as the policies see them.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from policies.baselines import GeometricPolicy, SlotBoxes
from policies.planner import EXPOSURE_WEIGHT, plan, plan_exposure
from twin.rl.label_store import LabelSet


def _yaw(quat: np.ndarray) -> np.ndarray:
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def contested(ls: LabelSet) -> np.ndarray:
    """States where a choice can hit or miss (see the module docstring)."""
    t = ls.target_slot
    present = (t >= 0) & ls.valid[np.arange(len(ls)), np.maximum(t, 0)]
    target_ok = ls.labelled[np.arange(len(ls)), np.maximum(t, 0)] & present
    hit = ls.labelled & (ls.progress > 0)
    miss = ls.labelled & (ls.progress <= 0)
    return present & ~target_ok & hit.any(1) & miss.any(1)


def hit_rates(ls: LabelSet, critic: Any, weight: float = EXPOSURE_WEIGHT, seed: int = 0
              ) -> dict[str, dict[str, float | None]]:
    """Per scenario (and ``all``): states judged and the hit rate of every planner above (None:
    no contested state)."""
    rng = np.random.default_rng(seed)
    geometric = GeometricPolicy()
    chooser: dict[str, Callable[[int], int]] = {}

    def boxes(i: int) -> SlotBoxes:
        return SlotBoxes(ls.pos[i].astype(float), ls.size[i].astype(float), _yaw(ls.quat[i].astype(float)))

    def paper(i: int) -> int:
        return plan(critic, ls.obs[i], int(ls.target_slot[i]), ls.pos[i], ls.labelled[i], rng).choice

    def influence(i: int) -> int:
        d = plan(critic, ls.obs[i], int(ls.target_slot[i]), ls.pos[i], ls.labelled[i], rng)
        return int(np.nanargmax(np.where(ls.labelled[i], np.abs(d.influence), -np.inf)))

    def geo(i: int) -> int:
        return geometric(ls.obs[i], int(ls.target_slot[i]), boxes(i), ls.labelled[i], rng)

    chooser.update(paper=paper, influence=influence, geometric=geo)
    if getattr(critic, "x_head", None) is not None:
        from policies.label_train import goal_of

        goal = goal_of(ls) if getattr(critic, "goal_dim", 0) else None
        chooser["exposure"] = lambda i: plan_exposure(critic, ls.obs[i], int(ls.target_slot[i]), ls.pos[i],
                                                      ls.labelled[i], weight,
                                                      None if goal is None else goal[i]).choice
    rows = np.flatnonzero(contested(ls))
    hits: dict[str, list[tuple[str, float]]] = {k: [] for k in (*chooser, "chance")}
    for i in rows:
        s = str(ls.scenario[i])
        good = ls.labelled[i] & (ls.progress[i] > 0)
        hits["chance"].append((s, float(good.sum() / ls.labelled[i].sum())))
        for name, choose in chooser.items():
            hits[name].append((s, float(good[choose(int(i))])))
    out: dict[str, dict[str, float | None]] = {}
    for s in [*sorted(set(ls.scenario[rows].tolist())), "all"]:
        row: dict[str, float | None] = {"states": float(sum(1 for sc, _ in hits["chance"] if s in (sc, "all")))}
        for name, vals in hits.items():
            v = [h for sc, h in vals if s in (sc, "all")]
            row[name] = float(np.mean(v)) if v else None
        out[s] = row
    return out

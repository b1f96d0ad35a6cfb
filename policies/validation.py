"""Critic validation: does Q rank objects like the true cost of removing them?

For a held-out scene (scenario, seed) and every valid object, the true cost is measured by
removing that object from a snapshot of the same state in the chosen mode — reward
``-O_d - 0.1·D_total`` (minus the env's failure penalty) — and the state is restored. Per
scene: the Spearman rank correlation between Q and the true reward, and whether the critic's
best object is among the three truly cheapest (ties counted generously: its true reward ≥ the
third-best true reward). Per scenario: the means over scenes.

Many removals cost almost nothing (D of a few 0.1 mm from settling), and ranking that noise is
meaningless, so a second Spearman treats true rewards within ``TIE_RESOLUTION`` (0.001, i.e.
1 cm of D) as ties. A third, ``spearman_feasible``, ranks only the objects the removal skill
finds graspable — what the planner chooses among in physical episodes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from scipy.stats import spearmanr

from policies.critic import QCritic
from twin.rl.env import RemovalEnv
from twin.rl.episode import feasible_slots

TIE_RESOLUTION = 0.001  # reward units: 1 cm of disturbance (O_d steps are 1)


@dataclass
class SceneValidation:
    scenario: str
    seed: int
    slots: list[int]
    q: list[float]
    reward: list[float]
    spearman: float
    best_in_top3: bool
    extra: dict[str, Any] = field(default_factory=dict)


def validate_critics(
    critics: Sequence[QCritic], env: RemovalEnv, scenario: str, seed: int, objects: int | None = None
) -> list[SceneValidation]:
    """Several critics on one scene, one `SceneValidation` each, in order: the true costs are
    measured once and every critic is judged on them. A critic reading another feature set than
    ``env`` gets its columns rebuilt from the observed boxes (`twin.rl.features.state_for`)."""
    from twin.rl.features import state_for
    from twin.sim.physics import TABLE_TOP_Z

    env.reset(seed=seed, options={"scenario": scenario, "scenario_seed": seed, "objects": objects})
    obs = env.last
    assert obs is not None
    q_alls = []
    for c in critics:
        state = state_for(obs.obs, obs.boxes, TABLE_TOP_Z, c.feature_set)
        with torch.no_grad():
            q_alls.append(c.q_all(torch.as_tensor(state, dtype=torch.float32)).numpy())
    # Every valid object is a candidate in both modes: in physical mode an object the skill
    # cannot grasp fails at once, and its true cost is the env's failure penalty.
    feasible = feasible_slots(obs)
    slots = [int(i) for i in np.flatnonzero(obs.valid)]
    rewards = []
    for slot in slots:
        snap = env.snapshot()
        out = env.remove_slot(slot)
        rewards.append(out.reward - (0.0 if out.success else env.failure_penalty))
        env.restore(snap)
    tied = list(np.round(np.asarray(rewards) / TIE_RESOLUTION) * TIE_RESOLUTION)
    third = sorted(rewards, reverse=True)[min(2, len(rewards) - 1)] if rewards else math.nan
    can = [i for i, sl in enumerate(slots) if feasible[sl]]  # what the planner chooses among
    extra = {"feasible": len(can)}
    results = []
    for q_all in q_alls:
        q = [float(q_all[s]) for s in slots]
        best = int(np.argmax(q)) if q else -1
        hit = bool(best >= 0 and rewards[best] >= third)
        results.append(SceneValidation(scenario, seed, slots, q, list(rewards), _spearman(q, rewards), hit,
                                       {"spearman_ties": _spearman(q, tied), **extra,
                                        "spearman_feasible": _spearman([q[i] for i in can],
                                                                       [rewards[i] for i in can])}))
    return results


def _spearman(a: list[float], b: list[float]) -> float:
    if len(a) >= 3 and np.ptp(a) > 0 and np.ptp(b) > 0:
        return float(spearmanr(a, b).statistic)
    return math.nan


def summarise(scenes: list[SceneValidation]) -> list[dict[str, Any]]:
    rows = []
    for s in sorted({v.scenario for v in scenes}, key=[v.scenario for v in scenes].index):
        vs = [v for v in scenes if v.scenario == s]
        rhos = [v.spearman for v in vs if math.isfinite(v.spearman)]
        ties = [v.extra["spearman_ties"] for v in vs if math.isfinite(v.extra["spearman_ties"])]
        feas = [v.extra.get("spearman_feasible", math.nan) for v in vs]
        feas = [r for r in feas if math.isfinite(r)]
        rows.append(
            {
                "scenario": s,
                "scenes": len(vs),
                "objects_scored": sum(len(v.slots) for v in vs),
                "spearman_mean": float(np.mean(rhos)) if rhos else math.nan,
                "spearman_min": float(np.min(rhos)) if rhos else math.nan,
                "spearman_ties_mean": float(np.mean(ties)) if ties else math.nan,
                "spearman_feasible_mean": float(np.mean(feas)) if feas else math.nan,
                "best_in_top3": float(np.mean([v.best_in_top3 for v in vs])) if vs else math.nan,
                "seeds": [v.seed for v in vs],
            }
        )
    return rows

"""Critic validation: does Q rank objects like the true cost of removing them?

For a held-out scene (scenario, seed) and every valid object, the true cost is measured by
removing that object from a snapshot of the same state in the chosen mode — reward
``-O_d - 0.1·D_total`` (minus the env's failure penalty) — and the state is restored. Per
scene: the Spearman rank correlation between Q and the true reward, and whether the critic's
best object is among the three truly cheapest (ties counted generously: its true reward ≥ the
third-best true reward). Per scenario: the means over scenes.

Many removals cost almost nothing (D of a few 0.1 mm from settling), and ranking that noise is
meaningless, so a second Spearman treats true rewards within ``TIE_RESOLUTION`` (0.001, i.e.
1 cm of D) as ties.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from scipy.stats import spearmanr

from policies.critic import Critic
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


def validate_scene(
    critic: Critic, env: RemovalEnv, scenario: str, seed: int, objects: int | None = None
) -> SceneValidation:
    env.reset(seed=seed, options={"scenario": scenario, "scenario_seed": seed, "objects": objects})
    obs = env.last
    assert obs is not None
    with torch.no_grad():
        q_all = critic.q_all(torch.as_tensor(obs.obs, dtype=torch.float32)).numpy()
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
    q = [float(q_all[s]) for s in slots]
    rho = _spearman(q, rewards)
    rho_ties = _spearman(q, list(np.round(np.asarray(rewards) / TIE_RESOLUTION) * TIE_RESOLUTION))
    best = int(np.argmax(q)) if q else -1
    third = sorted(rewards, reverse=True)[min(2, len(rewards) - 1)] if rewards else math.nan
    hit = bool(best >= 0 and rewards[best] >= third)
    return SceneValidation(scenario, seed, slots, q, rewards, rho, hit,
                           {"spearman_ties": rho_ties, "feasible": int(feasible[slots].sum()) if slots else 0})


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
        rows.append(
            {
                "scenario": s,
                "scenes": len(vs),
                "objects_scored": sum(len(v.slots) for v in vs),
                "spearman_mean": float(np.mean(rhos)) if rhos else math.nan,
                "spearman_min": float(np.min(rhos)) if rhos else math.nan,
            "spearman_ties_mean": float(np.mean(ties)) if ties else math.nan,
                "best_in_top3": float(np.mean([v.best_in_top3 for v in vs])) if vs else math.nan,
                "seeds": [v.seed for v in vs],
            }
        )
    return rows

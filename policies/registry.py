"""Policies by name, as the episode runner's `twin.rl.episode.Policy` (observation, feasible, rng).

``clutternav`` (the planner), ``clutternav_exposure`` (its variant with the set critic's
exposure head), ``random``, ``conservative`` (argmax Q), ``geometric`` (occlusion
heuristic), ``sac_her`` (goal-conditioned SAC+HER, shipped weights), ``oracle`` (one-step
lookahead on physics snapshots) and ``lookahead`` (multi-step search on snapshots, budgeted:
`policies.lookahead`). Each factory takes the critic and the environment; ``info()``
returns what the last decision looked like (per-object Q, influence, score for the planner).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from policies.baselines import (
    ClutterNavPolicy,
    ConservativePolicy,
    ExposurePolicy,
    GeometricPolicy,
    RandomPolicy,
    SlotBoxes,
    SlotPolicy,
)
from policies.critic import QCritic
from twin.errors import UsageError
from twin.rl.env import RemovalEnv
from twin.rl.episode import Policy
from twin.rl.observe import Observation


@dataclass
class NamedPolicy:
    name: str
    fn: Policy
    info: Callable[[], dict[str, Any]] = field(default=lambda: {})

    def __call__(self, obs: Observation, feasible: np.ndarray, rng: np.random.Generator) -> int:
        return self.fn(obs, feasible, rng)


def as_episode_policy(base: SlotPolicy, n_max: int, feature_set: str | None = None
                      ) -> Policy:
    """``base`` on the slot view of an observation; ``feature_set``: the columns a critic reads —
    rebuilt from the observed boxes when the observation carries another set. When the target is
    not seen (perception: hidden under the pile) a policy with a ``hidden_target`` method is asked
    that instead; the others get the first valid slot as the target (the paper's code has no
    such case: it reads the target from the simulator)."""
    from twin.rl.features import state_for
    from twin.sim.physics import TABLE_TOP_Z

    def call(obs: Observation, feasible: np.ndarray, rng: np.random.Generator) -> int:
        state = state_for(obs.obs, obs.boxes, TABLE_TOP_Z, feature_set)
        boxes = SlotBoxes.from_boxes(obs.boxes, n_max)
        hidden = getattr(base, "hidden_target", None)
        if obs.target_slot is None and hidden is not None:
            return int(hidden(state, boxes, feasible, rng))
        target = obs.target_slot if obs.target_slot is not None else int(np.flatnonzero(obs.valid)[0])
        return int(base(state, target, boxes, feasible, rng))

    return call


def _decision(planner: ClutterNavPolicy | ExposurePolicy) -> Callable[[], dict[str, Any]]:
    def info() -> dict[str, Any]:
        d = planner.last
        if d is None:
            return {}

        def clean(a: np.ndarray) -> list[float | None]:
            return [None if not np.isfinite(v) else round(float(v), 5) for v in a]

        return {"q": clean(d.q), "influence": clean(d.influence), "score": clean(d.score), "choice": int(d.choice)}

    return info


def _needs(critic: QCritic | None, name: str) -> QCritic:
    if critic is None:
        raise UsageError(f"policy {name!r} needs a critic")
    return critic


def _random(critic: QCritic | None, env: RemovalEnv, opts: Mapping[str, Any]) -> NamedPolicy:
    return NamedPolicy("random", as_episode_policy(RandomPolicy(), env.n_max))


def _geometric(critic: QCritic | None, env: RemovalEnv, opts: Mapping[str, Any]) -> NamedPolicy:
    return NamedPolicy("geometric", as_episode_policy(GeometricPolicy(), env.n_max))


def _conservative(critic: QCritic | None, env: RemovalEnv, opts: Mapping[str, Any]) -> NamedPolicy:
    q = _needs(critic, "conservative")
    return NamedPolicy("conservative", as_episode_policy(ConservativePolicy(q), env.n_max, q.feature_set))


def _clutternav(critic: QCritic | None, env: RemovalEnv, opts: Mapping[str, Any]) -> NamedPolicy:
    planner = ClutterNavPolicy(_needs(critic, "clutternav"))
    fn = as_episode_policy(planner, env.n_max, planner.critic.feature_set)
    return NamedPolicy("clutternav", fn, _decision(planner))


def _exposure(critic: QCritic | None, env: RemovalEnv, opts: Mapping[str, Any]) -> NamedPolicy:
    planner = ExposurePolicy(_needs(critic, "clutternav_exposure"))
    fn = as_episode_policy(planner, env.n_max, planner.critic.feature_set)
    return NamedPolicy("clutternav_exposure", fn, _decision(planner))


def _oracle(critic: QCritic | None, env: RemovalEnv, opts: Mapping[str, Any]) -> NamedPolicy:
    from policies.oracle import OraclePolicy

    oracle = OraclePolicy(env)
    return NamedPolicy("oracle", oracle, lambda: dict(oracle.last))


def _lookahead(critic: QCritic | None, env: RemovalEnv, opts: Mapping[str, Any]) -> NamedPolicy:
    from policies.lookahead import LookaheadParams, LookaheadPolicy

    policy = LookaheadPolicy(env, LookaheadParams(budget=int(opts.get("lookahead_budget", LookaheadParams.budget))))
    return NamedPolicy("lookahead", policy, lambda: dict(policy.last))


def _sac_her(critic: QCritic | None, env: RemovalEnv, opts: Mapping[str, Any]) -> NamedPolicy:
    from policies.her import load_her_policy

    return NamedPolicy("sac_her", load_her_policy(env))


FACTORIES: dict[str, Callable[[QCritic | None, RemovalEnv, Mapping[str, Any]], NamedPolicy]] = {
    "clutternav": _clutternav,
    "clutternav_exposure": _exposure,
    "random": _random,
    "conservative": _conservative,
    "sac_her": _sac_her,
    "geometric": _geometric,
    "oracle": _oracle,
    "lookahead": _lookahead,
}
POLICIES = tuple(FACTORIES)
# The policies whose choices depend on the critic (the others ignore ``--weights``).
READS_CRITIC = frozenset({"clutternav", "clutternav_exposure", "conservative"})


def make_policy(name: str, critic: QCritic | None, env: RemovalEnv,
                options: Mapping[str, Any] | None = None) -> NamedPolicy:
    """The named policy bound to ``env`` (the oracle, the lookahead and SAC+HER need it);
    ``options``: settings some policies read (``lookahead_budget``)."""
    if name not in FACTORIES:
        raise UsageError(f"unknown policy {name!r}; allowed: {', '.join(FACTORIES)}")
    return FACTORIES[name](critic, env, options or {})

"""Baselines share the planner's signature, pick only valid feasible slots and run episodes."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_sac import StackEnv

from policies.baselines import (
    ClutterNavPolicy,
    ConservativePolicy,
    GeometricPolicy,
    RandomPolicy,
    SlotBoxes,
    SlotPolicy,
    footprint,
    rectangles_overlap,
)
from policies.critic import Critic
from twin.errors import UsageError
from twin.geometry.box import Box


def critic_for(env: StackEnv) -> Critic:
    torch.manual_seed(0)
    shape = env.observation_space.shape
    assert shape is not None
    return Critic(shape[0], shape[1] - 1, (32, 32))


def boxes_of(env: StackEnv) -> SlotBoxes:
    return SlotBoxes(env.positions(), env.sizes(), np.zeros(env.n_max))


def run_episode(env: StackEnv, policy: SlotPolicy, seed: int) -> list[int]:
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    removed: list[int] = []
    done = False
    while not done:
        slot = policy(obs, info["target"], boxes_of(env), None, rng)
        assert obs[slot, -1] == 1.0
        action = np.full(env.n_max, -1.0, np.float32)
        action[slot] = 1.0
        obs, _, term, trunc, info = env.step(action)
        assert info["slot"] == slot
        removed.append(slot)
        done = term or trunc
    return removed


@pytest.mark.parametrize("name", ["random", "conservative", "geometric", "clutternav"])
def test_each_policy_ends_on_the_target_without_repeating_a_slot(name: str) -> None:
    env = StackEnv(stacks=(3, 2, 3), target="bottom")
    critic = critic_for(env)
    policies: dict[str, SlotPolicy] = {
        "random": RandomPolicy(),
        "conservative": ConservativePolicy(critic),
        "geometric": GeometricPolicy(),
        "clutternav": ClutterNavPolicy(critic),
    }
    removed = run_episode(env, policies[name], seed=3)
    assert removed[-1] == env.target and len(set(removed)) == len(removed)


def test_the_occlusion_heuristic_is_minimal_where_random_choices_are_not() -> None:
    """Eight seeded shuffles of three stacks, target at the bottom of one: the geometric policy
    removes exactly the boxes above the target, top first, and then the target, every time —
    an order uniformly random choices (which may take anything, the target included) rarely hit."""
    env = StackEnv(stacks=(3, 2, 3), target="bottom", shuffle=True)
    hits = 0
    for seed in range(8):
        _, info = env.reset(seed=seed)
        t = info["target"]
        above = [int(s) for s in np.flatnonzero((env.stack == env.stack[t]) & (env.level > env.level[t]))]
        occlusion_order = [*sorted(above, key=lambda s: -env.level[s]), t]
        assert run_episode(env, GeometricPolicy(), seed) == occlusion_order
        hits += run_episode(env, RandomPolicy(), seed) == occlusion_order
    assert hits <= 2, f"random choices followed the occlusion order on {hits} of 8 seeds"


def test_geometric_clears_the_stack_top_down_then_takes_the_target() -> None:
    env = StackEnv(stacks=(2, 4, 1), target="bottom", shuffle=True)
    _, info = env.reset(seed=5)
    target = info["target"]
    above_target = [int(s) for s in np.flatnonzero((env.stack == 0) & (env.level > 0))]
    removed = run_episode(env, GeometricPolicy(), seed=5)
    assert removed == [*above_target, target]  # one box above the bottom of stack 0, then it


def test_geometric_blockers_follow_rotated_footprints_and_chains() -> None:
    n = 5
    boxes = [
        Box("target", np.array([0.5, 0.0, 0.03]), np.array([0.08, 0.08, 0.06])),
        # a plank resting on the target, rotated 45°, reaching out over +x
        Box("plank", np.array([0.56, 0.06, 0.09]), np.array([0.2, 0.04, 0.06]),
            np.array([np.cos(np.pi / 8), 0, 0, np.sin(np.pi / 8)])),
        Box("on_plank", np.array([0.61, 0.11, 0.15]), np.array([0.05, 0.05, 0.06])),
        Box("beside", np.array([0.62, -0.1, 0.03]), np.array([0.08, 0.08, 0.06])),
        Box("high_far", np.array([0.9, 0.3, 0.30]), np.array([0.08, 0.08, 0.06])),
    ]
    sb = SlotBoxes.from_boxes(boxes, n)
    obs = np.zeros((n, 3))
    obs[:, -1] = 1.0
    policy = GeometricPolicy(margin=0.0)
    assert sorted(policy.blockers(obs[:, -1] == 1, 0, sb)) == [1, 2]
    rng = np.random.default_rng(0)
    assert policy(obs, 0, sb, None, rng) == 2  # highest blocker first
    feasible = np.array([True, True, False, True, True])
    assert policy(obs, 0, sb, feasible, rng) == 1
    assert policy(obs, 0, sb, np.array([False, False, False, True, True]), rng) == 4


def test_rectangle_overlap_separating_axes() -> None:
    a = footprint(np.zeros(3), np.array([0.1, 0.1, 0.1]), 0.0, 0.0)
    diamond = footprint(np.array([0.12, 0.12, 0]), np.array([0.1, 0.1, 0.1]), np.pi / 4, 0.0)
    assert not rectangles_overlap(a, diamond)  # the corners' boxes overlap, the shapes do not
    assert rectangles_overlap(a, footprint(np.array([0.07, 0.07, 0]), np.array([0.1, 0.1, 0.1]),
                                           np.pi / 4, 0.0))
    assert rectangles_overlap(a, footprint(np.array([0.105, 0, 0]), np.array([0.1, 0.1, 0.1]),
                                           0.0, 0.01))


def test_random_is_seeded_and_conservative_is_masked_argmax_q() -> None:
    env = StackEnv(stacks=(3, 3, 2))
    obs, info = env.reset(seed=11)
    boxes, target = boxes_of(env), info["target"]
    picks = [RandomPolicy()(obs, target, boxes, None, np.random.default_rng(s)) for s in range(20)]
    again = [RandomPolicy()(obs, target, boxes, None, np.random.default_rng(s)) for s in range(20)]
    assert picks == again and all(obs[p, -1] == 1 for p in picks) and len(set(picks)) > 1
    critic = critic_for(env)
    with torch.no_grad():
        q = critic.q_all(torch.as_tensor(obs)).numpy()
    feasible = obs[:, -1] == 1
    best = int(np.argmax(q))
    assert ConservativePolicy(critic)(obs, target, boxes, None, np.random.default_rng(0)) == best
    feasible[best] = False
    if feasible.any():
        second = int(np.argmax(np.where(feasible, q, -np.inf)))
        assert ConservativePolicy(critic)(obs, target, boxes, feasible, np.random.default_rng(0)) \
            == second
    with pytest.raises(UsageError, match="no valid object is feasible"):
        RandomPolicy()(obs, target, boxes, np.zeros(env.n_max, bool), np.random.default_rng(0))

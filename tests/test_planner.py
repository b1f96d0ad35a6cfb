"""ClutterNav planner: integrated gradients, spatial decay, normalisation, choice, determinism."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from policies.critic import Critic
from policies.planner import K_SAMPLES, LAMBDA_PER_M, plan
from twin.errors import UsageError

N_MAX, F = 12, 4


def scene(seed: int, n_obj: int = 8) -> tuple[np.ndarray, np.ndarray, int]:
    rng = np.random.default_rng(seed)
    obs = np.zeros((N_MAX, F + 1))
    slots = rng.permutation(N_MAX)[:n_obj]
    obs[slots, :F] = rng.uniform(0.05, 1, (n_obj, F))
    obs[slots, -1] = 1.0
    pos = np.zeros((N_MAX, 3))
    pos[slots] = rng.uniform([0.3, -0.2, 0.0], [0.7, 0.2, 0.3], (n_obj, 3))
    return obs, pos, int(slots[0])


def smooth_critic(seed: int = 0) -> Critic:
    torch.manual_seed(seed)
    return Critic(N_MAX, F, (16, 16), "tanh").double()


def affine_critic(c: np.ndarray, v: np.ndarray) -> Critic:
    """Q(s, e_i) = c_i + v·vec(s) + const exactly (ReLU kept in its linear part)."""
    critic = Critic(N_MAX, F, (1, 1), "relu").double()
    sd = critic.state_dim
    with torch.no_grad():
        critic.fc1.weight.zero_()
        critic.fc1.weight[0, :sd] = torch.as_tensor(v.ravel())
        critic.fc1.weight[0, sd:] = torch.as_tensor(c)
        critic.fc1.bias.fill_(100.0)
        critic.fc2.weight.fill_(1.0)
        critic.fc2.bias.zero_()
        critic.fc3.weight.fill_(1.0)
        critic.fc3.bias.fill_(-100.0)
    return critic


def test_integrated_gradients_match_finite_differences() -> None:
    critic = smooth_critic()
    obs, pos, target = scene(1)
    d = plan(critic, obs, target, pos, rng=42)
    # K path points α in [0, 1), drawn from the seed: the same seed gives the same ones, another
    # seed other ones (the gradient check below holds at whichever were drawn).
    assert d.alphas.shape == (K_SAMPLES,) and np.all((d.alphas >= 0) & (d.alphas < 1))
    np.testing.assert_array_equal(plan(critic, obs, target, pos, rng=42).alphas, d.alphas)
    assert not np.allclose(plan(critic, obs, target, pos, rng=43).alphas, d.alphas)
    onehot = torch.zeros(1, N_MAX, dtype=torch.float64)
    onehot[0, target] = 1.0

    def q_target(s: np.ndarray) -> float:
        with torch.no_grad():
            return float(critic(torch.as_tensor(s)[None], onehot))

    eps = 1e-6
    for i in np.flatnonzero(obs[:, -1]):
        direction = np.zeros_like(obs)
        direction[i] = obs[i]  # s_i − s_base,i
        base = obs.copy()
        base[i] = 0.0
        fd = [(q_target(base + a * direction + eps * direction)
               - q_target(base + a * direction - eps * direction)) / (2 * eps) for a in d.alphas]
        decay = np.exp(-LAMBDA_PER_M * np.linalg.norm(pos[i] - pos[target]))
        assert d.influence[i] == pytest.approx(decay * np.mean(fd), rel=1e-6, abs=1e-10)


def test_spatial_decay_and_normalisation_exactly_as_specified() -> None:
    obs, pos, target = scene(2)
    rng = np.random.default_rng(3)
    c, v = rng.normal(size=N_MAX), rng.normal(size=(N_MAX, F + 1))
    d = plan(affine_critic(c, v), obs, target, pos, rng=0)
    valid = obs[:, -1] == 1
    dist = np.linalg.norm(pos - pos[target], axis=1)
    g_ref = np.exp(-2.0 * dist) * (v * obs).sum(1)  # constant gradient v: IG = v_i · s_i
    np.testing.assert_allclose(d.influence[valid], g_ref[valid], rtol=1e-9)
    q, g = d.q[valid], np.abs(d.influence[valid])
    ref = (q - q.min()) / (q.max() - q.min()) + (g - g.min()) / (g.max() - g.min())
    np.testing.assert_allclose(d.score[valid], ref, rtol=1e-9)
    assert np.isnan(d.q[~valid]).all() and np.isnan(d.score[~valid]).all()
    # Moving object j away by 0.3 m (features unchanged) scales G_j by exp(-2 * 0.3 m) exactly.
    j = int(np.flatnonzero(valid & (np.arange(N_MAX) != target))[0])
    moved = pos.copy()
    moved[j] = pos[target] + (pos[j] - pos[target]) * (dist[j] + 0.3) / dist[j]
    d2 = plan(affine_critic(c, v), obs, target, moved, rng=0)
    assert d2.influence[j] == pytest.approx(d.influence[j] * np.exp(-2.0 * 0.3), rel=1e-9)


def test_target_is_chosen_when_it_is_the_best_object() -> None:
    obs, pos, target = scene(4)
    c = np.zeros(N_MAX)
    c[target] = 1.0  # the target is the easiest to remove ...
    v = np.zeros((N_MAX, F + 1))
    v[target] = 1.0  # ... and the only object influencing its own score
    d = plan(affine_critic(c, v), obs, target, pos)
    assert d.choice == target and d.score[target] == pytest.approx(2.0)
    feasible = np.ones(N_MAX, bool)
    feasible[target] = False
    assert plan(affine_critic(c, v), obs, target, pos, feasible).choice != target


def test_masked_and_infeasible_slots_are_never_chosen() -> None:
    obs, pos, target = scene(5)
    empty = int(np.flatnonzero(obs[:, -1] == 0)[0])
    c = np.zeros(N_MAX)
    c[empty] = 50.0  # the critic would love the empty slot
    v = np.random.default_rng(6).normal(size=(N_MAX, F + 1))
    critic = affine_critic(c, v)
    for seed in range(5):
        feasible = np.random.default_rng(seed).uniform(size=N_MAX) < 0.6
        feasible[target] = True
        d = plan(critic, obs, target, pos, feasible, rng=seed)
        assert obs[d.choice, -1] == 1 and feasible[d.choice]


def test_deterministic_under_a_seed_and_batched_in_one_forward() -> None:
    critic = smooth_critic(1)
    obs, pos, target = scene(7, n_obj=10)
    calls: list[int] = []
    critic.fc2.register_forward_hook(lambda m, i, o: calls.append(int(np.prod(o.shape[:-1]))))
    a = plan(critic, obs, target, pos, rng=np.random.default_rng(9))
    assert calls == [N_MAX, 10 * 5]  # q_all (one row per slot), then all n·K gradients at once
    b = plan(critic, obs, target, pos, rng=np.random.default_rng(9))
    c = plan(critic, obs, target, pos, rng=np.random.default_rng(10))
    np.testing.assert_array_equal(a.influence, b.influence)
    np.testing.assert_array_equal(a.score, b.score)
    assert a.choice == b.choice and not np.array_equal(a.influence, c.influence)


def test_bad_input_is_a_usage_error() -> None:
    critic = smooth_critic()
    obs, pos, target = scene(8)
    empty = int(np.flatnonzero(obs[:, -1] == 0)[0])
    with pytest.raises(UsageError, match="target slot"):
        plan(critic, obs, empty, pos)
    with pytest.raises(UsageError, match="positions must be"):
        plan(critic, obs, target, pos[:, :2])
    with pytest.raises(UsageError, match="no valid object is feasible"):
        plan(critic, obs, target, pos, np.zeros(N_MAX, bool))

"""SAC+HER baseline: the goal env, its reward under relabelling, training, loading and acting."""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.vec_env import DummyVecEnv

from policies.her import SHIPPED, SuccessDoneHerBuffer, her_slot, load_her_actor, load_her_policy
from policies.her_env import GoalRemovalEnv, goal_reached
from policies.her_train import plot_her_training, train_her
from policies.registry import make_policy
from policies.sac import RemovalSAC, replay_path_for
from twin.errors import UsageError
from twin.rl.env import RemovalEnv
from twin.rl.episode import run_episode
from twin.rl.observe import Observation

SMALL: dict[str, Any] = {"mode": "delete", "objects": (10, 12)}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 120-step training run on small piles (weights .pt, logs beside)."""
    root = tmp_path_factory.mktemp("her")
    env_fn = functools.partial(GoalRemovalEnv, max_steps=12, **SMALL)
    return train_her(env_fn, 120, seed=3, out=root / "her.pt", checkpoint_every=60, log_dir=root / "log",
                     progress=False, hidden=(32, 32), goal_dim=8, enc_hidden=16, batch_size=32, learning_starts=40,
                     command="test", removal_mode="delete")


def _episode(env: GoalRemovalEnv, seed: int, target_after: int) -> list[tuple]:
    """Random removals, then the target (so the episode has a success); per step
    (obs, next_obs, reward, info)."""
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out, done, k = [], False, 0
    while not done:
        action = rng.uniform(-1, 1, env.n_max).astype(np.float32)
        t = env.base.last.target_slot if env.base.last is not None else None
        if k >= target_after and t is not None:
            action[t] = 2.0
        nxt, r, term, trunc, info = env.step(action)
        out.append((obs, nxt, r, info))
        obs, done, k = nxt, term or trunc, k + 1
    return out


def test_goal_env_passes_gymnasium_and_sb3_checkers() -> None:
    env = GoalRemovalEnv(**SMALL)
    gym_check_env(env, skip_render_check=True)
    sb3_check_env(env, warn=False)
    assert isinstance(env.observation_space, gym.spaces.Dict)
    assert env.observation_space["desired_goal"].shape == (env.n_cols,)


def test_compute_reward_is_vectorised_and_matches_step_rewards() -> None:
    env = GoalRemovalEnv(**SMALL)
    steps = _episode(env, seed=5, target_after=3)
    achieved = np.stack([nxt["achieved_goal"] for _, nxt, _, _ in steps])
    desired = np.stack([nxt["desired_goal"] for _, nxt, _, _ in steps])
    infos = np.array([info for *_, info in steps])
    rewards = np.array([r for _, _, r, _ in steps], np.float32)
    batch = env.compute_reward(achieved, desired, infos)
    assert batch.shape == (len(steps),)
    np.testing.assert_array_equal(batch, rewards)
    # the removed object's row is the achieved goal; success exactly at the target's removal
    for obs, nxt, _, info in steps:
        np.testing.assert_array_equal(nxt["achieved_goal"], obs["observation"][info["slot"]])
        assert info["is_success"] == info["target_removed"]
    assert steps[-1][3]["target_removed"] and not any(i["target_removed"] for *_, i in steps[:-1])
    costs = np.array([i["removal_cost"] for *_, i in steps])
    np.testing.assert_allclose(rewards, -(1.0 - np.eye(len(steps))[-1]) - env.disturbance_weight * costs, atol=1e-6)
    # HER relabelling: the goal "what step k removed" is reached by step t iff t == k
    cross = goal_reached(achieved[:, None, :], achieved[None, :, :])
    np.testing.assert_array_equal(cross, np.eye(len(steps), dtype=bool))
    relabelled = env.compute_reward(achieved, achieved, infos)
    np.testing.assert_allclose(relabelled, -env.disturbance_weight * costs, atol=1e-6)
    with pytest.raises(UsageError, match="removal_cost"):
        env.compute_reward(achieved, desired, [{}] * len(steps))


def test_relabelled_transitions_end_where_their_goal_is_reached(tiny: Path) -> None:
    ckpt = tiny.parent / "log" / "checkpoints" / "sac_her_60_steps.zip"
    assert ckpt.is_file(), "training wrote no checkpoint"
    vec = DummyVecEnv([functools.partial(GoalRemovalEnv, max_steps=12, **SMALL)])
    model = RemovalSAC.load(ckpt, env=vec, device="cpu")
    model.load_replay_buffer(replay_path_for(ckpt), truncate_last_traj=False)
    buf = model.replay_buffer
    assert isinstance(buf, SuccessDoneHerBuffer)
    n = buf.pos
    idx = np.flatnonzero(buf.ep_length[:n, 0] > 0)  # transitions of finished episodes
    assert idx.size > 10
    data = buf._get_virtual_samples(idx, np.zeros(idx.size, int))
    reached = goal_reached(data.next_observations["achieved_goal"].numpy(), data.observations["desired_goal"].numpy())
    np.testing.assert_array_equal(data.dones.numpy().ravel(), reached.astype(np.float32))
    assert reached.any() and not reached.all()  # both kinds were sampled
    assert np.all(buf.actions[:n, 0].sum(axis=1) == 1.0)  # one-hot slot actions


def test_tiny_training_writes_weights_that_load(tiny: Path) -> None:
    meta = json.loads(tiny.with_suffix(".json").read_text())
    assert meta["steps"] == 120 and meta["seed"] == 3 and meta["command"] == "test"
    actor, loaded = load_her_actor(tiny, n_max=40, n_cols=12)
    assert loaded["goal_dim"] == 8 and actor.features_extractor.goal_dim == 8
    png = plot_her_training(tiny.parent / "log", tiny.parent / "curve.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_policy_never_returns_masked_or_infeasible_slot(tiny: Path) -> None:
    env = RemovalEnv(**SMALL)
    policy = load_her_policy(env, tiny)
    actor, _ = load_her_actor(tiny)
    env.reset(seed=2)
    obs = env.last
    assert obs is not None and obs.target_slot is not None
    rng = np.random.default_rng(0)
    valid = obs.valid
    for _ in range(40):
        feasible = rng.random(env.n_max) < 0.3
        slot = policy(obs, feasible, rng)
        allowed = feasible & valid
        assert allowed[slot] if allowed.any() else valid[slot]
    # the actor's favourite slot, made infeasible, is never returned
    best = her_slot(actor, obs, valid)
    feasible = valid.copy()
    feasible[best] = False
    assert her_slot(actor, obs, feasible) != best
    # a single valid slot: it is the answer whatever the scores
    lone = obs.obs.copy()
    lone[:, -1] = 0.0
    lone[7, -1] = 1.0
    single = Observation(lone, obs.boxes, obs.names, 7)
    assert her_slot(actor, single, np.zeros(env.n_max, bool)) == 7
    with pytest.raises(UsageError, match="bool mask of 40 slots"):
        her_slot(actor, obs, np.ones(5, bool))
    empty = Observation(np.zeros_like(lone), obs.boxes, obs.names, None)
    with pytest.raises(UsageError, match="no valid object"):
        her_slot(actor, empty, np.ones(env.n_max, bool))


def test_bad_weights_files_give_clear_errors(tiny: Path, tmp_path: Path) -> None:
    env = RemovalEnv(**SMALL)
    missing = tmp_path / "none.pt"
    with pytest.raises(UsageError, match=r"none\.pt: file not found"):
        load_her_policy(env, missing)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a torch file")
    with pytest.raises(UsageError, match=r"junk\.pt: unreadable"):
        load_her_policy(env, junk)
    cut = tmp_path / "cut.pt"
    cut.write_bytes(tiny.read_bytes()[:2000])
    with pytest.raises(UsageError, match=r"cut\.pt: unreadable or truncated"):
        load_her_policy(env, cut)
    other = tmp_path / "other.pt"
    torch.save({"format": "clutternav-critic/1", "state_dict": {}}, other)
    with pytest.raises(UsageError, match=r"other\.pt: not a clutternav-sac-her/1 file"):
        load_her_policy(env, other)
    blob = torch.load(tiny, weights_only=True)
    blob["state_dict"] = {k: v[:1] for k, v in blob["state_dict"].items()}
    bad = tmp_path / "bad.pt"
    torch.save(blob, bad)
    with pytest.raises(UsageError, match=r"bad\.pt: tensors do not match"):
        load_her_policy(env, bad)
    blob = torch.load(tiny, weights_only=True)
    blob["state_dict"] = {k: torch.full_like(v, float("nan")) if v.is_floating_point() else v
                          for k, v in blob["state_dict"].items()}
    nan = tmp_path / "nan.pt"
    torch.save(blob, nan)
    with pytest.raises(UsageError, match=r"nan\.pt: parameter .* holds NaN or infinite values"):
        load_her_policy(env, nan)
    small = RemovalEnv(n_max=20, objects=(5, 8))
    with pytest.raises(UsageError, match=r"her\.pt: trained for n_max=40, observations have 20"):
        load_her_policy(small, tiny)


def test_shipped_sac_her_weights_load_and_say_how_they_were_trained() -> None:
    """The shipped weights load into the env they were trained for; that they choose well (far
    fewer removals than random on a pyramid) is checked in
    `test_eval_demo.test_policies_differ_where_the_pile_makes_them_differ`."""
    assert SHIPPED.is_file(), f"shipped weights {SHIPPED} missing"
    meta = json.loads(SHIPPED.with_suffix(".json").read_text())
    assert meta["removal_mode"] == "delete" and meta["command"].startswith("clutternav train --algo her")
    env = RemovalEnv(mode="delete")
    policy = make_policy("sac_her", None, env)
    res = run_episode(env, policy, "sac_her", "stack", scenario_seed=7, max_steps=12, seed=0)
    above = 9 - int(res.target.split("_")[-1])  # a stack: only the top is ever graspable
    assert res.success and res.removals == above + 1 and res.steps[-1].object == res.target

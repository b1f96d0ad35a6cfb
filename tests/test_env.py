"""`ClutterNav/Removal-v0`: the env checkers, masking, seeded resets, the episode runner."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import twin.rl.env  # noqa: F401  (registers the id)
from twin.errors import UsageError
from twin.rl.env import ENV_ID, RemovalEnv
from twin.rl.episode import feasible_slots, run_episode


@pytest.fixture(scope="module")
def env():
    e = RemovalEnv(mode="delete", scenarios=("clutter",), objects=(8, 12))
    yield e
    e.close()


def test_env_checkers_pass(env):
    check_env(env, skip_render_check=True)
    with pytest.warns(UserWarning):  # SB3 only warns that the observation is 2-D
        sb3_check_env(env, warn=True)


def test_registered_id_builds_the_env():
    e = gym.make(ENV_ID, mode="delete", objects=(5, 6))
    obs, info = e.reset(seed=1)
    assert obs.shape == e.observation_space.shape and "target" in info
    e.close()


def test_masked_slots_are_never_removed(env):
    obs, _ = env.reset(seed=5)
    valid = obs[:, -1] > 0.5
    action = np.where(valid, -1.0, 1.0).astype(np.float32)  # the invalid slots score highest
    for _ in range(3):
        obs_next, _, term, trunc, info = env.step(action)
        assert valid[info["slot"]]
        valid = obs_next[:, -1] > 0.5
        action = np.where(valid, -1.0, 1.0).astype(np.float32)
        if term or trunc:
            break


def test_seeded_reset_reproduces_the_episode(env):
    def roll(seed):
        obs, info = env.reset(seed=seed)
        rewards, slots = [], []
        rng = np.random.default_rng(0)
        for _ in range(3):
            obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, env.n_max).astype(np.float32))
            rewards.append(r)
            slots.append(info["slot"])
            if term or trunc:
                break
        return obs, rewards, slots

    a, b, c = roll(11), roll(11), roll(12)
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1] == b[1] and a[2] == b[2]
    assert not np.array_equal(a[0], c[0])


def test_reward_is_the_papers_formula(env):
    env.reset(seed=2)
    _, r, _, _, info = env.step(np.zeros(env.n_max, np.float32))
    o = info["outcome"]
    assert r == pytest.approx(-o["moved"] - 0.1 * o["disturbance_m"])


def test_episode_runner_reaches_the_target(env):
    def top_down(obs, feasible, rng):  # remove the feasible object highest up
        z = [b.pos[2] if b is not None and f else -np.inf for b, f in zip(obs.boxes, feasible, strict=True)]
        return int(np.argmax(z))

    res = run_episode(env, top_down, "top_down", "stack", 3, max_steps=12)
    # a 10-box stack box_00 (bottom) .. box_09: exactly the boxes above the target go, top first
    k = int(res.target.split("_")[-1])
    assert res.success and [s.object for s in res.steps] == [f"box_{i:02d}" for i in range(9, k - 1, -1)]
    assert res.attempts == len(res.steps)
    assert all(s.outcome["success"] for s in res.steps)


def test_feasibility_in_a_stack_is_only_the_top(env):
    env.reset(seed=0, options={"scenario": "stack", "scenario_seed": 0})
    feas = feasible_slots(env.last)
    assert feas.sum() == 1 and env.last.names[int(np.flatnonzero(feas)[0])] == "box_09"


@pytest.mark.parametrize("kwargs, match", [
    (dict(mode="teleport"), "unknown removal mode"),
    (dict(source="lidar"), "unknown source"),
    (dict(scenarios=("heap",)), "unknown scenario"),
    (dict(objects=(0, 5)), "objects range"),
])
def test_bad_env_arguments(kwargs, match):
    with pytest.raises(UsageError, match=match):
        RemovalEnv(**kwargs)

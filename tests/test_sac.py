"""SAC training of the removability critic on a synthetic stacks environment.

`StackEnv` follows the ``ClutterNav/Removal-v0`` spec exactly (observation Box(0, 1, (n_max,
F+1)) with the mask last, action Box(-1, 1, (n_max,)) of scores, the best-scoring valid slot is
removed, reward ``-O_d - 0.1·D_total``, ``info["slot"]`` and ``info["outcome"]``) on a toy
physics: boxes of height 6 cm on a few stacks; removing a box makes every box above it drop one
box height (each of them moved, by 0.06 m).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3.common.env_checker import check_env

from policies.sac import RemovalSAC, replay_path_for, straight_through_onehot, train
from policies.weights import load_critic

BOX_H = 0.06  # m
PITCH = 0.12  # m between stacks along x


class StackEnv(gym.Env):
    """Boxes on stacks. ``stacks``: fixed heights, or None for 1-3 random stacks of 1-3 boxes;
    ``shuffle``: random slot per box (else slots 0.. in stack order, bottom first); ``target``:
    fixed "bottom" of stack 0, or None for a random box."""

    metadata = {"render_modes": []}  # noqa: RUF012  (gymnasium declares it on Env)
    feature_names = ("x", "y", "z", "n_above", "stack_height", "dist_centroid")
    removal_mode = "delete"

    def __init__(self, n_max: int = 40, stacks: tuple[int, ...] | None = None,
                 shuffle: bool = True, target: str | None = None, max_steps: int = 20) -> None:
        self.n_max, self.stacks, self.shuffle = n_max, stacks, shuffle
        self.target_rule, self.max_steps = target, max_steps
        nf = len(self.feature_names)
        self.obs_shape = (n_max, nf + 1)
        self.observation_space = spaces.Box(0.0, 1.0, self.obs_shape, np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (n_max,), np.float32)
        self.stack = np.zeros(n_max, int)
        self.level = np.full(n_max, -1)
        self.target, self.steps = 0, 0

    def positions(self) -> np.ndarray:
        pos = np.zeros((self.n_max, 3))
        ok = self.level >= 0
        pos[ok, 0] = 0.4 + PITCH * self.stack[ok]
        pos[ok, 2] = (self.level[ok] + 0.5) * BOX_H
        return pos

    def sizes(self) -> np.ndarray:
        return np.tile([0.08, 0.08, BOX_H], (self.n_max, 1))

    def _obs(self) -> np.ndarray:
        ok = self.level >= 0
        obs = np.zeros(self.obs_shape, np.float32)
        if not ok.any():
            return obs
        pos = self.positions()
        height = np.array([np.sum(ok & (self.stack == s)) for s in self.stack])
        above = height - 1 - self.level
        dist = np.linalg.norm(pos - pos[ok].mean(0), axis=1)
        raw = np.column_stack([pos, above, height, dist])[ok]
        span = raw.max(0) - raw.min(0)
        obs[ok, :-1] = np.where(span > 0, (raw - raw.min(0)) / np.where(span > 0, span, 1), 0)
        obs[ok, -1] = 1.0
        return obs

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        heights = self.stacks or tuple(rng.integers(1, 4, size=rng.integers(1, 4)))
        n = int(sum(heights))
        slots = rng.permutation(self.n_max)[:n] if self.shuffle else np.arange(n)
        self.stack[:], self.level[:] = 0, -1
        k = 0
        for s, h in enumerate(heights):
            for lv in range(int(h)):
                self.stack[slots[k]], self.level[slots[k]] = s, lv
                k += 1
        self.target = int(slots[0]) if self.target_rule == "bottom" else int(rng.choice(slots))
        self.steps = 0
        return self._obs(), {"target": self.target}

    def step(self, action: np.ndarray):
        ok = self.level >= 0
        slot = int(np.argmax(np.where(ok, action, -np.inf)))
        above = ok & (self.stack == self.stack[slot]) & (self.level > self.level[slot])
        moved = int(above.sum())
        self.level[above] -= 1
        self.level[slot] = -1
        self.steps += 1
        disturbance = moved * BOX_H
        reward = -moved - 0.1 * disturbance
        terminated = slot == self.target or not (self.level >= 0).any()
        truncated = not terminated and self.steps >= self.max_steps
        outcome = {"slot": slot, "objects_moved": moved, "disturbance_m": disturbance}
        info = {"slot": slot, "outcome": outcome, "target": self.target}
        return self._obs(), float(reward), bool(terminated), bool(truncated), info


def stack_of_three() -> StackEnv:
    return StackEnv(stacks=(3,), shuffle=False)


def random_stacks() -> StackEnv:
    return StackEnv()


def test_synthetic_env_follows_the_spec() -> None:
    check_env(StackEnv(), warn=True)
    env = stack_of_three()
    obs, _ = env.reset(seed=0)
    assert obs.shape == (40, 7) and obs[:3, -1].tolist() == [1, 1, 1] and not obs[3:].any()
    _, reward, _, _, info = env.step(np.ones(40, np.float32))  # all tie -> slot 0 (bottom)
    assert info["slot"] == 0 and reward == pytest.approx(-2 - 0.1 * 2 * BOX_H)


def test_straight_through_is_onehot_of_best_valid_slot_with_softmax_gradient() -> None:
    scores = torch.tensor([[0.9, 0.2, -0.5, 0.1]], requires_grad=True)
    mask = torch.tensor([[0.0, 1.0, 1.0, 1.0]])
    enc = straight_through_onehot(scores, mask, tau=0.5)
    assert enc.tolist() == [[0.0, 1.0, 0.0, 0.0]]
    enc[0, 3].backward()
    assert scores.grad is not None
    assert scores.grad[0, 0] == 0.0 and scores.grad[0, 3] > 0.0 and scores.grad[0, 1] < 0.0
    assert not straight_through_onehot(scores, torch.zeros(1, 4), 0.5).any()


def test_training_ranks_the_top_of_a_stack_of_three_cheapest(tmp_path: Path) -> None:
    out = train(stack_of_three, steps=300, n_envs=1, seed=1, out=tmp_path / "critic.pt",
                checkpoint_every=10_000, log_dir=tmp_path / "log", progress=False,
                hidden=(64, 64), batch_size=64, learning_starts=60, gradient_steps=2)
    critic, meta = load_critic(out, n_max=40, n_features=6)
    assert meta.steps == 300 and meta.removal_mode == "delete" and meta.gamma == 0.0
    assert meta.feature_names == StackEnv.feature_names
    # provenance: how long it took and which code made it (a 40-hex commit, +dirty allowed)
    assert meta.extra["wall_time_s"] > 0.0
    assert re.fullmatch(r"[0-9a-f]{40}(\+dirty)?|unknown", meta.extra["commit"])
    obs, _ = stack_of_three().reset(seed=0)
    with torch.no_grad():
        q = critic.q_all(torch.as_tensor(obs)).numpy()
    assert int(np.argmax(q)) == 2, q[:3]  # top box (slot 2) cheapest
    assert q[2] > q[1] > q[0], q[:3]
    assert np.isneginf(q[3:]).all()
    # Q approximates the immediate reward (gamma = 0): top 0, middle -1.006, bottom -2.012.
    assert q[:3] == pytest.approx([-2.012, -1.006, 0.0], abs=0.2)
    assert "train/critic_loss" in (tmp_path / "log" / "progress.csv").read_text()


def test_replay_buffer_stores_the_removed_slot_and_training_resumes(tmp_path: Path) -> None:
    log = tmp_path / "log"
    train(random_stacks, steps=80, n_envs=2, seed=3, out=tmp_path / "a.pt", checkpoint_every=40,
          log_dir=log, progress=False, hidden=(32, 32), batch_size=16, learning_starts=20)
    ckpt = log / "checkpoints" / "sac_40_steps.zip"
    assert ckpt.is_file() and replay_path_for(ckpt).is_file()
    model = RemovalSAC.load(log / "checkpoints" / "sac_80_steps.zip")
    model.load_replay_buffer(replay_path_for(log / "checkpoints" / "sac_80_steps.zip"))
    buf = model.replay_buffer
    assert buf is not None
    n = buf.buffer_size if buf.full else buf.pos
    acts = buf.actions[:n].reshape(-1, 40)
    obs = buf.observations[:n].reshape(-1, 40, 7)
    assert np.all(acts.sum(1) == 1.0) and set(np.unique(acts)) == {0.0, 1.0}
    assert np.all(obs[np.arange(len(acts)), acts.argmax(1), -1] == 1.0)  # a valid slot
    out = train(random_stacks, steps=120, n_envs=2, seed=3, out=tmp_path / "b.pt",
                checkpoint_every=1000, resume_from=ckpt, log_dir=log, progress=False)
    _, meta = load_critic(out)
    assert meta.steps == 120 and meta.hidden == (32, 32)
    assert (log / "progress_from_40.csv").is_file()


def test_same_seed_same_critic(tmp_path: Path) -> None:
    kw: dict[str, Any] = dict(steps=120, n_envs=1, checkpoint_every=10_000, progress=False,
                              hidden=(32, 32), batch_size=32, learning_starts=40)
    a = train(random_stacks, seed=5, out=tmp_path / "a.pt", log_dir=tmp_path / "la", **kw)
    b = train(random_stacks, seed=5, out=tmp_path / "b.pt", log_dir=tmp_path / "lb", **kw)
    c = train(random_stacks, seed=6, out=tmp_path / "c.pt", log_dir=tmp_path / "lc", **kw)
    sa, sb, sc = (load_critic(p)[0].state_dict() for p in (a, b, c))
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert not all(torch.equal(sa[k], sc[k]) for k in sa)
    header = (tmp_path / "la" / "progress.csv").read_text().splitlines()[0]
    assert "rollout/ep_rew_mean" in header and "train/critic_loss" in header


@pytest.mark.slow
def test_critic_trained_on_random_stacks_generalises(tmp_path: Path) -> None:
    """The paper's 3,000 steps on random stacks with shuffled slots, both cores (~1 min)."""
    from scipy.stats import spearmanr

    out = train(random_stacks, steps=3000, n_envs=2, seed=0, out=tmp_path / "c.pt",
                checkpoint_every=100_000, log_dir=tmp_path / "log", progress=False)
    critic, _ = load_critic(out)
    rho, top_free = [], 0
    for s in range(40):
        env = StackEnv(stacks=(3, 3, 2))
        obs, _ = env.reset(seed=1000 + s)
        ok = obs[:, -1] == 1
        with torch.no_grad():
            q = critic.q_all(torch.as_tensor(obs)).numpy()
        height = np.array([np.sum(ok & (env.stack == env.stack[i])) for i in range(env.n_max)])
        cost = (height - 1 - env.level)[ok]  # boxes that move
        rho.append(spearmanr(q[ok], -cost).statistic)
        top_free += int(cost[np.argmax(q[ok])] == 0)
    assert np.mean(rho) > 0.5 and top_free >= 28, (np.mean(rho), top_free)

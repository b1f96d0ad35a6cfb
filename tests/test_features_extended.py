"""The extended feature set (support and room, `twin.rl.support`): equivariance, determinism, a
hand-built pyramid that the support columns tell apart, and critics trained on a synthetic
env with a known cost that rank it with both feature sets."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from scipy.stats import spearmanr

from policies.sac import train
from policies.weights import load_critic
from twin.geometry.box import Box
from twin.rl.features import FEATURE_SETS, build_state, feature_names, observation, raw_features
from twin.rl.support import SUPPORT_NAMES
from twin.sim.physics import TABLE_TOP_Z

H = 0.08  # m, box side


def _box(name: str, x: float, y: float, level: int, yaw: float = 0.0) -> Box:
    q = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    return Box(name, np.array([x, y, TABLE_TOP_Z + (level + 0.5) * H + 0.0005 * level]), np.full(3, H), q)


def _mini_pyramid() -> list[Box]:
    """Three boxes in a row (5 mm apart) and two bridging them: the middle one carries both."""
    base = [_box(f"b{i}", 0.5 + (i - 1) * 0.085, 0.0, 0) for i in range(3)]
    top = [_box(f"t{i}", 0.5 + (i - 0.5) * 0.085, 0.0, 1) for i in range(2)]
    return base + top


def _col(rows: np.ndarray, name: str) -> np.ndarray:
    return rows[:, FEATURE_SETS["extended"].index(name)]


def test_the_middle_of_a_pyramid_base_differs_from_its_corner():
    rows = raw_features(_mini_pyramid(), TABLE_TOP_Z, "extended")
    on_top, load, layer = _col(rows, "on_top"), _col(rows, "load_above"), _col(rows, "layer")
    assert on_top.tolist() == [1, 2, 1, 0, 0]  # the middle base box carries both top boxes
    assert load[1] == pytest.approx(2 * H ** 3) and load[0] == pytest.approx(H ** 3)
    assert layer.tolist() == [0, 0, 0, 1, 1]
    assert _col(rows, "rests_on").tolist() == [0, 0, 0, 2, 2]
    assert _col(rows, "above_nbrs")[3] == pytest.approx(0.0, abs=1e-3)  # level with the other top box
    assert _col(rows, "above_nbrs")[1] == pytest.approx(-H, abs=2e-3)  # a base box is a box lower
    # the paper's columns cannot tell the middle from the corners apart as well: both on the table,
    # same size, same yaw
    paper = rows[:, : len(FEATURE_SETS["paper"])]
    assert paper[1, FEATURE_SETS["paper"].index("bottom")] == pytest.approx(paper[0, 5])


def test_extended_features_are_deterministic_and_permutation_equivariant():
    rng = np.random.default_rng(3)
    boxes = [_box(f"k{i}", 0.4 + 0.09 * (i % 4), 0.09 * (i // 4), i // 8, float(rng.uniform(-0.3, 0.3)))
             for i in range(12)]
    a = raw_features(boxes, TABLE_TOP_Z, "extended")
    np.testing.assert_array_equal(a, raw_features(boxes, TABLE_TOP_Z, "extended"))
    perm = rng.permutation(len(boxes))
    b = raw_features([boxes[i] for i in perm], TABLE_TOP_Z, "extended")
    np.testing.assert_allclose(b, a[perm], atol=1e-12)
    feats, mask = build_state(boxes, TABLE_TOP_Z, list(range(12)), 40, "extended")
    assert feats.shape == (40, len(FEATURE_SETS["extended"])) and mask.sum() == 12
    assert feats.min() >= 0 and feats.max() <= 1 and not feats[12:].any()
    assert len(SUPPORT_NAMES) == len(FEATURE_SETS["extended"]) - len(FEATURE_SETS["paper"])


class KnownCostEnv(gym.Env):
    """2–4 stacks of three boxes at random places (real `Box` records, the twin's own features;
    slots in stack order, as the twin gives every object its own slot); removing a box
    moves every box above it down one level: reward ``-O_d - 0.1·D`` with O_d the boxes above and
    D = O_d × 8 cm. A known cost: boxes above."""

    metadata = {"render_modes": []}  # noqa: RUF012
    removal_mode = "delete"

    def __init__(self, feature_set: str = "paper", n_max: int = 40) -> None:
        self.feature_set, self.n_max = feature_set, n_max
        self.feature_names = feature_names(feature_set)
        self.observation_space = spaces.Box(0.0, 1.0, (n_max, len(self.feature_names) + 1), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (n_max,), np.float32)
        self.stacks: list[list[int]] = []
        self.xy: dict[int, tuple[float, float]] = {}
        self.steps = 0

    def boxes(self) -> list[Box | None]:
        out: list[Box | None] = [None] * self.n_max
        for column in self.stacks:
            for level, slot in enumerate(column):
                out[slot] = _box(f"s{slot}", *self.xy[slot], level)
        return out

    def _obs(self) -> np.ndarray:
        boxes = self.boxes()
        slots = [i for i, b in enumerate(boxes) if b is not None]
        f, m = build_state([boxes[i] for i in slots], TABLE_TOP_Z, slots, self.n_max, self.feature_set)  # type: ignore[misc]
        return observation(f, m)

    def cost(self, slot: int) -> int:
        column = next(c for c in self.stacks if slot in c)
        return len(column) - 1 - column.index(slot)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        n = int(rng.integers(2, 5))
        slots = list(range(3 * n))  # slot = 3·stack + level, as the twin keeps an object's slot
        self.stacks, self.xy = [slots[3 * k: 3 * k + 3] for k in range(n)], {}
        for k, column in enumerate(self.stacks):
            x, y = 0.35 + 0.14 * k + float(rng.uniform(-0.02, 0.02)), float(rng.uniform(-0.1, 0.1))
            for s in column:
                self.xy[s] = (x, y)
        self.steps = 0
        return self._obs(), {}

    def step(self, action: np.ndarray):
        valid = self._obs()[:, -1] > 0.5
        slot = int(np.argmax(np.where(valid, action, -np.inf)))
        moved = self.cost(slot)
        for column in self.stacks:
            if slot in column:
                column.remove(slot)
        self.stacks = [c for c in self.stacks if c]
        self.steps += 1
        reward = -moved - 0.1 * moved * H
        done = not self.stacks
        info = {"slot": slot, "outcome": {"moved": moved}}
        return self._obs(), float(reward), done, (not done and self.steps >= 6), info


@pytest.mark.parametrize("feature_set", ["paper", "extended"])
def test_a_critic_learns_a_known_cost_with_either_feature_set(tmp_path: Path, feature_set: str):
    out = train(lambda: KnownCostEnv(feature_set), steps=400, n_envs=1, seed=0, out=tmp_path / "c.pt",
                checkpoint_every=10_000, log_dir=tmp_path / "log", progress=False, hidden=(64, 64),
                batch_size=64, learning_starts=100, gradient_steps=2)
    critic, meta = load_critic(out)
    assert critic.feature_set == feature_set and meta.feature_names == feature_names(feature_set)
    rho = []
    env = KnownCostEnv(feature_set)
    for s in range(20):
        obs, _ = env.reset(seed=500 + s)
        valid = np.flatnonzero(obs[:, -1] > 0.5)
        with torch.no_grad():
            q = critic.q_all(torch.as_tensor(obs)).numpy()
        rho.append(spearmanr(q[valid], [-env.cost(int(i)) for i in valid]).statistic)
    assert np.mean(rho) >= 0.9, (feature_set, np.mean(rho))

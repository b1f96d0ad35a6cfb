"""Goal variant of `ClutterNav/Removal-v0` for SAC + hindsight experience replay (paper, Sec. III).

A `gymnasium` GoalEnv-style environment around `twin.rl.env.RemovalEnv` (same scenarios, modes,
action and removal); only the observation and the reward change:

* ``observation``: the padded state ``(N_max, F+1)`` with the mask last, as the base env.
* ``desired_goal`` ``(F+1,)``: the target's row of the *current* state (its normalised features
  and mask 1). Once the target is removed it keeps the row it had when it was removed.
* ``achieved_goal`` ``(F+1,)``: the row, in the state before the step, of the object the last
  step removed (zeros after ``reset``: mask 0, so it never equals a goal).

A goal is thus "the object whose row this is", in the scene's own feature space (the paper's
structured goal, not a one-hot slot). Success: ``max_j |achieved_j − desired_j| < GOAL_TOL`` —
the step removed exactly the goal object (two objects never share a row: positions differ).
HER relabelling (SB3's ``future`` strategy) replaces the goal of step t by the achieved goal of a
later step k of the same episode, i.e. "remove the object that step k removed": a real object
of the state at t (it is still present), rewarded only at the step that removes it.

Reward (sparse, per removal): ``r = −(1 − success) − β · c`` with ``c = O_d + 0.1·D_total (+ the
failure penalty)`` the base env's removal cost and ``β`` = ``disturbance_weight`` (0.2: moving five
objects costs as much as one more removal). ``c`` depends on the removal, not on the goal, so it
stays valid under relabelling; it travels in ``info["removal_cost"]`` (the HER buffer must store
infos: ``copy_info_dict=True``). `compute_reward` is vectorised over a batch of goals and infos.
Episodes end as in the base env: when the target is removed (in truth mode also the only way
the pile empties) or after ``max_steps``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from twin.errors import UsageError
from twin.rl.env import RemovalEnv

GOAL_TOL = 1e-4  # max abs difference of two feature rows that are the same object's
DISTURBANCE_WEIGHT = 0.2


def goal_reached(achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
    """(..., F+1), (..., F+1) -> (...) bool: the achieved row is the desired one."""
    diff = np.abs(np.asarray(achieved, np.float64) - np.asarray(desired, np.float64))
    return np.asarray(diff.max(axis=-1) < GOAL_TOL)


def _costs(info: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``info["removal_cost"]`` of one info dict or of a batch (list / array of dicts)."""
    items = [info] if isinstance(info, Mapping) else list(np.asarray(info, dtype=object).reshape(-1))
    try:
        cost = np.array([float(i["removal_cost"]) for i in items])
    except (KeyError, TypeError) as exc:
        raise UsageError(f"compute_reward needs info['removal_cost'] for every transition ({exc!r}); "
                         "store infos in the HER buffer (copy_info_dict=True)") from None
    if cost.size == 1:
        return np.broadcast_to(cost.reshape(()), shape)
    if cost.size != int(np.prod(shape)):
        raise UsageError(f"{cost.size} infos for a batch of {int(np.prod(shape))} goals")
    return cost.reshape(shape)


class GoalRemovalEnv(gym.Env[dict[str, np.ndarray], np.ndarray]):
    """Dict-observation goal env; ``**kwargs`` go to `RemovalEnv` (mode, source, scenarios, ...)."""

    metadata = {"render_modes": []}  # noqa: RUF012

    def __init__(self, disturbance_weight: float = DISTURBANCE_WEIGHT, **kwargs: Any) -> None:
        if not (np.isfinite(disturbance_weight) and disturbance_weight >= 0.0):
            raise UsageError(f"disturbance_weight must be a finite number >= 0, got {disturbance_weight}")
        self.base = RemovalEnv(**kwargs)
        self.disturbance_weight = float(disturbance_weight)
        state = self.base.observation_space
        assert state.shape is not None
        self.n_max, self.n_cols = int(state.shape[0]), int(state.shape[1])
        goal = gym.spaces.Box(0.0, 1.0, (self.n_cols,), np.float32)
        spaces = {"observation": state, "achieved_goal": goal, "desired_goal": goal}
        self.observation_space = gym.spaces.Dict(spaces)  # type: ignore[assignment]
        self.action_space = self.base.action_space
        self.removal_mode, self.feature_names = self.base.removal_mode, self.base.feature_names
        self._achieved = np.zeros(self.n_cols, np.float32)
        self._desired = np.zeros(self.n_cols, np.float32)

    def _target_row(self) -> np.ndarray | None:
        last = self.base.last
        assert last is not None
        return None if last.target_slot is None else last.obs[last.target_slot].copy()

    def _obs(self) -> dict[str, np.ndarray]:
        assert self.base.last is not None
        return {"observation": self.base.last.obs.copy(), "achieved_goal": self._achieved.copy(),
                "desired_goal": self._desired.copy()}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        _, info = self.base.reset(seed=seed, options=options)
        self._achieved = np.zeros(self.n_cols, np.float32)
        row = self._target_row()
        self._desired = np.zeros(self.n_cols, np.float32) if row is None else row
        return self._obs(), {"target_slot": info["target_slot"], "target": info["target"],
                             "scenario": info["scenario"], "scenario_seed": info["scenario_seed"]}

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        before = self.base.last
        assert before is not None
        _, base_reward, terminated, truncated, base_info = self.base.step(action)
        slot = int(base_info["slot"])
        self._achieved = before.obs[slot].copy()
        row = self._target_row()
        if row is not None:
            self._desired = row  # the target is still there: its row in the new state
        out = base_info["outcome"]
        info = {"slot": slot, "object": base_info["object"], "target_slot": base_info["target_slot"],
                "target_removed": bool(base_info["target_removed"]), "removal_cost": -float(base_reward),
                "disturbance_m": float(out["disturbance_m"]), "moved": int(out["moved"])}
        info["is_success"] = bool(goal_reached(self._achieved, self._desired))
        reward = float(self.compute_reward(self._achieved, self._desired, info))
        return self._obs(), reward, bool(terminated), bool(truncated), info

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray,
                       info: Mapping[str, Any] | Sequence[Mapping[str, Any]] | np.ndarray) -> np.ndarray:
        """``−(1 − success) − β·removal_cost`` per transition; batch shape of the goals."""
        success = goal_reached(achieved_goal, desired_goal)
        cost = _costs(info, success.shape)
        return np.asarray(-(1.0 - success.astype(np.float64)) - self.disturbance_weight * cost, np.float32)

    def close(self) -> None:
        self.base.close()

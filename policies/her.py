"""SAC + HER baseline: goal-conditioned SAC with a learnt goal feature encoder (paper, Fig. sac_her).

Networks (SB3 ``MultiInputPolicy`` on `policies.her_env.GoalRemovalEnv`'s Dict observation):

* `GoalFeatures` (one per actor and per critic, trained by their SAC losses): the goal row
  ``g`` (F+1) goes through the goal encoder ``φ`` (MLP F+1 → 64 → 32), every state row ``s_i``
  through a row encoder ``ψ`` (same shape); the features are
  ``[vec(s), φ(g), m_i · ⟨ψ(s_i), φ(g)⟩ / √32]`` — the flattened state, the goal embedding and a
  learnt per-slot match score (``m`` the mask), which lets the MLPs find the goal among the rows.
* Actor / critic: SB3's (256, 256) MLPs; the critic also gets the chosen row and its goal match
  (`GoalSlotCritic`). As in `policies.sac`, the actor's action is the
  straight-through one-hot of its tanh-Gaussian slot scores over the valid slots, and
  `policies.sac.RemovalSAC` stores ``one-hot(info["slot"])`` as each transition's action, so the
  critic ``Q(s, g, e_i)`` only ever sees the slot that was removed.
* Replay: SB3's ``HerReplayBuffer`` (``future`` goals, 4 per transition, infos stored for the
  disturbance term). `SuccessDoneHerBuffer` ends a relabelled transition where its goal is
  reached: removing the goal object ends that task, as removing the target ends the episode.

Shipped weights: the actor only, ``torch.save({"format", "metadata", "state_dict"})`` in a ``.pt``
(loaded with ``weights_only=True``) plus a ``.json`` sidecar with the training command, seed and
numbers. `load_her_policy` acts on an `twin.rl.observe.Observation` with the target's row as goal
and never picks an invalid or infeasible slot.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.her import HerReplayBuffer
from stable_baselines3.sac.policies import Actor, MultiInputPolicy

from policies.her_env import goal_reached
from policies.sac import straight_through_onehot
from twin.errors import UsageError
from twin.io import atomic_path, write_json
from twin.rl.observe import Observation

FORMAT = "clutternav-sac-her/1"
SHIPPED = Path(__file__).resolve().parent / "weights" / "sac_her_delete.pt"


def _mlp(n_in: int, hidden: int, n_out: int) -> torch.nn.Sequential:
    return torch.nn.Sequential(torch.nn.Linear(n_in, hidden), torch.nn.ReLU(), torch.nn.Linear(hidden, n_out))


class GoalFeatures(BaseFeaturesExtractor):
    """``[vec(s), φ(g), m ⊙ ψ(s)φ(g)/√d]`` from the Dict observation (see the module docstring)."""

    def __init__(self, observation_space: gym.spaces.Dict, goal_dim: int = 32, enc_hidden: int = 64) -> None:
        shape = observation_space["observation"].shape
        assert shape is not None
        n_max, n_cols = int(shape[0]), int(shape[1])
        super().__init__(observation_space, n_max * n_cols + goal_dim + n_max)
        self.goal_dim, self.enc_hidden = goal_dim, enc_hidden
        self.goal_encoder = _mlp(n_cols, enc_hidden, goal_dim)
        self.row_encoder = _mlp(n_cols, enc_hidden, goal_dim)

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        s, g = obs["observation"], obs["desired_goal"]
        phi = self.goal_encoder(g)  # (B, d)
        psi = self.row_encoder(s)  # (B, n, d)
        match = torch.einsum("bnd,bd->bn", psi, phi) / math.sqrt(self.goal_dim) * s[..., -1]
        return torch.cat([s.flatten(1), phi, match], dim=1)


class GoalSlotActor(Actor):
    """SB3 SAC actor whose action is the straight-through one-hot of its scores (valid slots)."""

    tau: float = 0.1

    def _encode(self, obs: dict[str, torch.Tensor], scores: torch.Tensor) -> torch.Tensor:
        return straight_through_onehot(scores, obs["observation"][..., -1], self.tau)

    def forward(self, obs: Any, deterministic: bool = False) -> torch.Tensor:
        return self._encode(obs, super().forward(obs, deterministic))

    def action_log_prob(self, obs: Any) -> tuple[torch.Tensor, torch.Tensor]:
        scores, log_prob = super().action_log_prob(obs)
        return self._encode(obs, scores), log_prob

    def scores(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """Deterministic slot scores ``tanh(μ)`` (before the one-hot), (B, n_max)."""
        return Actor.forward(self, obs, deterministic=True)


class GoalSlotCritic(ContinuousCritic):
    """SB3 twin critic whose MLPs also see what the one-hot action ``a`` picks out of the
    features: the chosen row ``aᵀs`` (F+1) and its goal match ``aᵀ match`` (1) — a bilinear term
    an MLP on ``[features, a]`` learns only slowly."""

    def __init__(self, *, features_dim: int, n_max: int, n_cols: int, **kwargs: Any) -> None:
        self.n_max, self.n_cols = n_max, n_cols
        super().__init__(features_dim=features_dim + n_cols + 1, **kwargs)

    def _with_choice(self, features: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        state = features[:, : self.n_max * self.n_cols].reshape(-1, self.n_max, self.n_cols)
        match = features[:, -self.n_max:]
        row = torch.einsum("bn,bnc->bc", actions, state)
        return torch.cat([features, row, (actions * match).sum(-1, keepdim=True), actions], dim=1)

    def forward(self, obs: Any, actions: torch.Tensor) -> tuple[torch.Tensor, ...]:
        with torch.set_grad_enabled(not self.share_features_extractor):
            features = self.extract_features(obs, self.features_extractor)
        x = self._with_choice(features, actions)
        return tuple(q(x) for q in self.q_networks)

    def q1_forward(self, obs: Any, actions: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            features = self.extract_features(obs, self.features_extractor)
        return self.q_networks[0](self._with_choice(features, actions))


class GoalSlotPolicy(MultiInputPolicy):
    """``MultiInputPolicy`` with `GoalSlotActor` and `GoalSlotCritic`; ``tau_softmax`` is the
    actor's softmax temperature."""

    def __init__(self, *args: Any, tau_softmax: float = 0.1, **kwargs: Any) -> None:
        self.tau_softmax = tau_softmax
        super().__init__(*args, **kwargs)

    def make_actor(self, features_extractor: Any = None) -> Actor:
        kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        actor = GoalSlotActor(**kwargs).to(self.device)
        actor.tau = self.tau_softmax
        return actor

    def make_critic(self, features_extractor: Any = None) -> ContinuousCritic:
        kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        shape = self.observation_space["observation"].shape  # type: ignore[index]
        return GoalSlotCritic(**kwargs, n_max=int(shape[0]), n_cols=int(shape[1])).to(self.device)


class SuccessDoneHerBuffer(HerReplayBuffer):
    """``HerReplayBuffer`` whose relabelled transitions are terminal exactly when the new goal is
    reached (SB3 keeps the stored episode ``done``, which belongs to the original goal)."""

    def _sample_goals(self, batch_indices: np.ndarray, env_indices: np.ndarray) -> np.ndarray:
        self._last_goals: np.ndarray = super()._sample_goals(batch_indices, env_indices)
        return self._last_goals

    def _get_virtual_samples(self, batch_indices: np.ndarray, env_indices: np.ndarray, env: Any = None) -> Any:
        data = super()._get_virtual_samples(batch_indices, env_indices, env)
        achieved = self.next_observations["achieved_goal"][batch_indices, env_indices]
        done = goal_reached(achieved, self._last_goals).astype(np.float32).reshape(-1, 1)
        return data._replace(dones=self.to_torch(done))


def policy_kwargs(hidden: tuple[int, ...] = (256, 256), goal_dim: int = 32, enc_hidden: int = 64,
                  tau_softmax: float = 0.1) -> dict[str, Any]:
    return {"net_arch": list(hidden), "tau_softmax": tau_softmax, "features_extractor_class": GoalFeatures,
            "features_extractor_kwargs": {"goal_dim": goal_dim, "enc_hidden": enc_hidden}}


def goal_spaces(n_max: int, n_cols: int) -> tuple[gym.spaces.Dict, gym.spaces.Box]:
    state = gym.spaces.Box(0.0, 1.0, (n_max, n_cols), np.float32)
    goal = gym.spaces.Box(0.0, 1.0, (n_cols,), np.float32)
    obs = gym.spaces.Dict({"observation": state, "achieved_goal": goal, "desired_goal": goal})
    return obs, gym.spaces.Box(-1.0, 1.0, (n_max,), np.float32)


def save_her_actor(path: str | Path, actor: GoalSlotActor, meta: dict[str, Any]) -> Path:
    """Write the actor (``.pt``) and ``.json`` sidecar; ``meta`` needs n_max, n_cols, hidden, goal_dim,
    enc_hidden, tau_softmax."""
    path = Path(path)
    if path.suffix != ".pt":
        raise UsageError(f"SAC+HER weights file must end in .pt, got {path}")
    state = {k: v.detach().cpu().float().clone() for k, v in actor.state_dict().items()}
    with atomic_path(path) as tmp:
        torch.save({"format": FORMAT, "metadata": meta, "state_dict": state}, tmp)
    write_json(path.with_suffix(".json"), {"format": FORMAT, **meta})
    return path


def load_her_actor(path: str | Path, n_max: int | None = None, n_cols: int | None = None
                   ) -> tuple[GoalSlotActor, dict[str, Any]]:
    """Load and validate shipped SAC+HER weights; any problem -> `UsageError` naming the file."""
    path = Path(path)
    if not path.is_file():
        raise UsageError(f"SAC+HER weights {path}: file not found (train with `clutternav train --algo her`)")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # truncated / not a torch file
        raise UsageError(f"SAC+HER weights {path}: unreadable or truncated ({type(exc).__name__})") from None
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise UsageError(f"SAC+HER weights {path}: not a {FORMAT} file")
    meta = blob.get("metadata", {})
    try:
        dims = int(meta["n_max"]), int(meta["n_cols"])
        kwargs = policy_kwargs(tuple(int(h) for h in meta["hidden"]), int(meta["goal_dim"]),
                               int(meta["enc_hidden"]), float(meta["tau_softmax"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise UsageError(f"SAC+HER weights {path}: metadata is incomplete ({exc!r})") from None
    for name, want, have in (("n_max", n_max, dims[0]), ("columns (F+1)", n_cols, dims[1])):
        if want is not None and want != have:
            raise UsageError(f"SAC+HER weights {path}: trained for {name}={have}, observations have {want}")
    obs_space, act_space = goal_spaces(*dims)
    policy = GoalSlotPolicy(obs_space, act_space, lambda _: 0.0, **kwargs)
    try:
        policy.actor.load_state_dict(blob["state_dict"])
    except (KeyError, RuntimeError) as exc:
        raise UsageError(f"SAC+HER weights {path}: tensors do not match the metadata ({exc})") from None
    bad = [k for k, v in blob["state_dict"].items() if not bool(torch.isfinite(v).all())]
    if bad:
        raise UsageError(f"SAC+HER weights {path}: parameter {bad[0]} holds NaN or infinite values (unusable)")
    actor = policy.actor
    assert isinstance(actor, GoalSlotActor)
    return actor.eval(), meta


def her_slot(actor: GoalSlotActor, obs: Observation, feasible: np.ndarray) -> int:
    """The allowed slot (valid and feasible; valid if none is feasible) with the best score."""
    valid = obs.valid
    feasible = np.asarray(feasible, bool).reshape(-1)
    if feasible.shape != valid.shape:
        raise UsageError(f"feasible must be a bool mask of {valid.size} slots, got {feasible.size} entries")
    allowed = feasible & valid
    if not allowed.any():
        allowed = valid
    if not allowed.any():
        raise UsageError("no valid object left to remove")
    t = obs.target_slot
    goal = obs.obs[t] if t is not None else np.zeros(obs.obs.shape[1], np.float32)
    batch = {"observation": obs.obs[None], "achieved_goal": np.zeros_like(goal)[None], "desired_goal": goal[None]}
    with torch.no_grad():
        scores = actor.scores({k: torch.as_tensor(v, dtype=torch.float32) for k, v in batch.items()})
    s = np.where(allowed, scores[0].numpy().astype(np.float64), -np.inf)
    return int(np.argmax(s))


def load_her_policy(env: Any, path: str | Path | None = None
                    ) -> Callable[[Observation, np.ndarray, np.random.Generator], int]:
    """The episode runner's ``policy(observation, feasible, rng) -> slot`` from SAC+HER weights
    (default: the shipped ``policies/weights/sac_her_delete.pt``), checked against ``env``."""
    shape = getattr(getattr(env, "observation_space", None), "shape", None)
    n_max, n_cols = (int(shape[0]), int(shape[1])) if shape is not None and len(shape) == 2 else (None, None)
    actor, _ = load_her_actor(SHIPPED if path is None else path, n_max, n_cols)

    def policy(obs: Observation, feasible: np.ndarray, rng: np.random.Generator) -> int:
        return her_slot(actor, obs, feasible)

    return policy


def read_meta(path: str | Path) -> dict[str, Any]:
    """The ``.json`` sidecar of a weights file (for READMEs and reports)."""
    return dict(json.loads(Path(path).with_suffix(".json").read_text()))

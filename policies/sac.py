"""SAC (stable-baselines3) whose critics are the removability `Critic`, trained on what we query.

The environment's action is one score per slot; it removes the best-scoring *valid* slot and
reports it as ``info["slot"]``. The planner queries ``Q(s, e_i)``, the value of removing slot
``i``. So every action the critic sees is a one-hot slot encoding:

* Replay: `RemovalSAC._store_transition` replaces the stored action (raw scores, or uniform
  samples during warm-up) by ``e_{info["slot"]}``, the slot the environment actually removed.
* Actor: `SlotActor` samples SAC's tanh-Gaussian scores ``u`` as usual and outputs the
  straight-through one-hot ``e_{argmax_valid u} + σ(u) − sg(σ(u))``, σ the softmax over valid
  slots at temperature ``τ`` (default 0.1), sg = stop-gradient. Its forward value is exactly a
  one-hot (the critic never sees an action off the one-hot set it is trained on), and the env,
  taking the argmax of it, removes that very slot; the actor gradient flows through σ. The
  entropy term keeps SAC's log-density of the scores ``u`` (it drives exploration of the
  argmax). The warm-up samples uniform scores, i.e. uniformly random valid removals.

Discount: ``gamma`` defaults to 0. The reward of one removal is ``-O_d - 0.1·D_total``, so with
γ = 0 the critic regresses ``Q(s, e_i) = E[r | s, remove i]``: the per-removal removability the
paper's planner normalises and differentiates, independent of the actor and of when the episode
ends (removing the target is terminal, any other removal is not; with γ > 0 that asymmetry and the
actor's future choices leak into Q). The planner supplies the look-ahead toward the target.

`train` runs SAC on SB3 vector envs (SubprocVecEnv when ``n_envs > 1``), saves checkpoints
(model + replay buffer) every ``checkpoint_every`` env steps, resumes from one, logs reward and
losses to ``log_dir/progress*.csv``, shows a tqdm bar and exports the first critic to ``out``.
"""

from __future__ import annotations

import functools
import re
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.logger import CSVOutputFormat, Logger
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.policies import BaseModel, ContinuousCritic
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv
from stable_baselines3.sac.policies import Actor, SACPolicy
from tqdm import tqdm

from policies.critic import Critic
from policies.weights import CriticMeta, code_commit, save_critic
from twin.errors import DataError, UsageError


def straight_through_onehot(scores: torch.Tensor, mask: torch.Tensor, tau: float) -> torch.Tensor:
    """(B, n) scores, (B, n) mask -> (B, n): one-hot of the best valid slot in value, gradient
    of the valid-slot softmax(scores / τ). Rows without a valid slot give zeros."""
    valid = mask >= 0.5
    logits = torch.where(valid, scores / tau, torch.full_like(scores, -1e9))
    soft = torch.softmax(logits, dim=-1)
    hard = torch.nn.functional.one_hot(logits.argmax(-1), scores.shape[-1]).to(scores.dtype)
    any_valid = valid.any(-1, keepdim=True).to(scores.dtype)
    return (hard + soft - soft.detach()) * any_valid


class SlotActor(Actor):
    """SB3's SAC actor whose action is the straight-through one-hot of its sampled scores."""

    tau: float = 0.1

    def _encode(self, obs: torch.Tensor, scores: torch.Tensor) -> torch.Tensor:
        return straight_through_onehot(scores, obs[..., -1].reshape(scores.shape), self.tau)

    def forward(self, obs: Any, deterministic: bool = False) -> torch.Tensor:
        return self._encode(obs, super().forward(obs, deterministic))

    def action_log_prob(self, obs: Any) -> tuple[torch.Tensor, torch.Tensor]:
        scores, log_prob = super().action_log_prob(obs)
        return self._encode(obs, scores), log_prob


class RemovabilityCritic(ContinuousCritic):
    """SB3 twin-critic container holding `Critic` modules (``qf0``, ``qf1``, ...)."""

    def __init__(
        self,
        observation_space: gym.spaces.Space,
        action_space: gym.spaces.Box,
        net_arch: list[int],
        features_extractor: Any,
        features_dim: int,
        activation_fn: type[torch.nn.Module] = torch.nn.ReLU,
        normalize_images: bool = True,
        n_critics: int = 2,
        share_features_extractor: bool = True,
    ) -> None:
        BaseModel.__init__(
            self, observation_space, action_space, features_extractor=features_extractor,
            normalize_images=normalize_images,
        )
        shape = observation_space.shape
        assert shape is not None
        n_max, n_cols = int(shape[0]), int(shape[1])
        act = {torch.nn.ReLU: "relu", torch.nn.ELU: "elu", torch.nn.Tanh: "tanh"}[activation_fn]
        self.share_features_extractor = share_features_extractor
        self.n_critics = n_critics
        self.q_networks: list[torch.nn.Module] = []
        for idx in range(n_critics):
            q_net = Critic(n_max, n_cols - 1, tuple(net_arch), act)
            self.add_module(f"qf{idx}", q_net)
            self.q_networks.append(q_net)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, ...]:
        with torch.set_grad_enabled(not self.share_features_extractor):
            features = self.extract_features(obs, self.features_extractor)
        return tuple(q(features, actions) for q in self.q_networks)

    def q1_forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            features = self.extract_features(obs, self.features_extractor)
        return self.q_networks[0](features, actions)


class RemovalSACPolicy(SACPolicy):
    """SAC policy with `SlotActor` and `RemovabilityCritic`; ``tau_softmax`` is τ above."""

    def __init__(self, *args: Any, tau_softmax: float = 0.1, **kwargs: Any) -> None:
        self.tau_softmax = tau_softmax
        super().__init__(*args, **kwargs)

    def make_actor(self, features_extractor: Any = None) -> Actor:
        kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        actor = SlotActor(**kwargs).to(self.device)
        actor.tau = self.tau_softmax
        return actor

    def make_critic(self, features_extractor: Any = None) -> ContinuousCritic:
        kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return RemovabilityCritic(**kwargs).to(self.device)


class RemovalSAC(SAC):
    """SAC that stores ``one-hot(info["slot"])`` as the action of every transition."""

    def _store_transition(
        self,
        replay_buffer: ReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: Any,
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        onehot = np.zeros_like(buffer_action)
        for env_i, info in enumerate(infos):
            slot = info.get("slot")
            if slot is None or not 0 <= int(slot) < onehot.shape[1]:
                raise UsageError(f"env info must carry the removed slot in 0..{onehot.shape[1] - 1}, "
                                 f"got info['slot'] = {slot!r}")
            onehot[env_i, int(slot)] = 1.0
        super()._store_transition(replay_buffer, onehot, new_obs, reward, dones, infos)


class _ProgressBar(BaseCallback):
    def __init__(self, total: int, enabled: bool) -> None:
        super().__init__()
        self.total, self.enabled = total, enabled
        self.bar: Any = None

    def _on_training_start(self) -> None:
        self.bar = tqdm(total=self.total, initial=self.num_timesteps, disable=not self.enabled,
                        desc="SAC", unit="step")

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        self.bar.close()


def _env_attr(vec: VecEnv, name: str, default: Any) -> Any:
    try:
        return vec.get_attr(name, indices=[0])[0]
    except Exception:  # the env does not define it (or a worker failed to report it)
        return default


def make_vec_env(env_fn: Callable[[], gym.Env], n_envs: int, start_method: str | None,
                 backend: str = "local") -> VecEnv:
    """Monitor-wrapped vector envs: ``local`` — DummyVecEnv for one env, SubprocVecEnv (one
    process each) for more; ``ray`` — `policies.ray_vec_env.RayVecEnv` (one Ray actor each; Ray
    must be initialised)."""
    if n_envs < 1:
        raise UsageError(f"n_envs must be >= 1, got {n_envs}")
    fns: list[Callable[[], gym.Env]] = [functools.partial(_monitored, env_fn) for _ in range(n_envs)]
    if backend == "ray":
        from policies.ray_vec_env import RayVecEnv

        return RayVecEnv(fns)
    return DummyVecEnv(fns) if n_envs == 1 else SubprocVecEnv(fns, start_method=start_method)


def _monitored(env_fn: Callable[[], gym.Env]) -> gym.Env:
    return Monitor(env_fn())


def resume(checkpoint: str | Path, vec: VecEnv) -> tuple[RemovalSAC, str]:
    """Load a checkpoint and its replay buffer to continue training; returns the model and the
    name of the CSV log to continue in."""
    checkpoint = Path(checkpoint)
    if not checkpoint.is_file():
        raise UsageError(f"checkpoint {checkpoint} not found")
    check_checkpoint(checkpoint)
    try:
        model = RemovalSAC.load(checkpoint, env=vec, device="cpu")
    except Exception as exc:  # SB3 raises what its unzip and unpickle raise
        raise DataError(f"checkpoint {checkpoint}: not a checkpoint of this trainer ({type(exc).__name__}: "
                        f"{str(exc).splitlines()[0][:120] if str(exc) else ''})") from None
    replay = replay_path_for(checkpoint)
    if replay.is_file():
        model.load_replay_buffer(replay)
    return model, f"progress_from_{model.num_timesteps}.csv"


def check_checkpoint(checkpoint: Path) -> None:
    """``checkpoint`` looks like an SB3 checkpoint (a zip holding ``data`` and ``policy.pth``),
    checked before anything is built or written: `DataError` otherwise."""
    import zipfile

    try:
        with zipfile.ZipFile(checkpoint) as z:
            names = set(z.namelist())
    except (OSError, zipfile.BadZipFile) as exc:
        raise DataError(f"checkpoint {checkpoint}: not an SB3 checkpoint (.zip from a train run's "
                        f"checkpoints folder): {exc}") from None
    missing = sorted({"data", "policy.pth"} - names)
    if missing:
        raise DataError(f"checkpoint {checkpoint}: not an SB3 checkpoint ({missing[0]} missing in the zip)")


def replay_path_for(checkpoint: Path) -> Path:
    """The replay buffer SB3's CheckpointCallback writes beside ``<prefix>_<N>_steps.zip``."""
    m = re.fullmatch(r"(.*)_(\d+)_steps\.zip", checkpoint.name)
    if m is None:
        return checkpoint.with_suffix(".replay.pkl")
    return checkpoint.with_name(f"{m.group(1)}_replay_buffer_{m.group(2)}_steps.pkl")


def train(
    env_fn: Callable[[], gym.Env],
    steps: int,
    n_envs: int = 1,
    seed: int = 0,
    out: str | Path = "critic.pt",
    checkpoint_every: int = 1000,
    resume_from: str | Path | None = None,
    log_dir: str | Path = "runs/sac",
    progress: bool = True,
    *,
    gamma: float = 0.0,
    hidden: Sequence[int] = (256, 256),
    learning_rate: float = 3e-4,
    batch_size: int = 256,
    learning_starts: int = 100,
    gradient_steps: int = 1,
    tau_softmax: float = 0.1,
    removal_mode: str | None = None,
    command: str | None = None,
    start_method: str | None = None,
    torch_threads: int = 1,
    init_critic: str | Path | None = None,
    backend: str = "local",
) -> Path:
    """Train SAC for ``steps`` env steps in total (a resumed run continues to that total) and
    write the critic to ``out`` (.pt + .json). Returns ``out``. ``init_critic`` warm-starts the Q
    networks from a critic file (e.g. fine-tuning the deletion critic on physical removals)."""
    if steps < 1 or checkpoint_every < 1:
        raise UsageError(f"steps and checkpoint_every must be >= 1, got {steps}, {checkpoint_every}")
    t0, commit = time.perf_counter(), code_commit()  # the code this run starts from
    torch.set_num_threads(torch_threads)
    log_dir = Path(log_dir)
    ckpt_dir = log_dir / "checkpoints"  # created once the model stands (a bad file leaves no folder)
    vec = make_vec_env(env_fn, n_envs, start_method, backend)
    space = vec.observation_space
    if not isinstance(space, gym.spaces.Box) or space.shape is None or len(space.shape) != 2:
        raise UsageError(f"observation space must be Box(n_max, F+1), got {space}")
    n_max, n_features = int(space.shape[0]), int(space.shape[1]) - 1
    if resume_from is not None:
        model, csv_name = resume(resume_from, vec)
    else:
        model = RemovalSAC(
            RemovalSACPolicy, vec, gamma=gamma, learning_rate=learning_rate, batch_size=batch_size,
            buffer_size=max(steps, batch_size), learning_starts=learning_starts,
            gradient_steps=gradient_steps, seed=seed, device="cpu",
            policy_kwargs={"net_arch": list(hidden), "tau_softmax": tau_softmax},
        )
        csv_name = "progress.csv"
        if init_critic is not None:  # warm start: every Q network (and its target) from a critic file
            from policies.weights import load_critic

            start, _ = load_critic(init_critic, n_max=n_max, n_features=n_features)
            state = start.state_dict()
            for net in (*model.critic.q_networks, *model.critic_target.q_networks):
                net.load_state_dict(state)
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    model.set_logger(Logger(str(log_dir), [CSVOutputFormat(str(log_dir / csv_name))]))
    callbacks = CallbackList([
        CheckpointCallback(max(checkpoint_every // n_envs, 1), str(ckpt_dir), name_prefix="sac",
                           save_replay_buffer=True),
        _ProgressBar(steps, progress),
    ])
    remaining = steps - model.num_timesteps
    if remaining > 0:
        model.learn(remaining, callback=callbacks, reset_num_timesteps=resume_from is None,
                    log_interval=4)
    model.save(ckpt_dir / f"sac_{model.num_timesteps}_steps.zip")
    model.save_replay_buffer(ckpt_dir / f"sac_replay_buffer_{model.num_timesteps}_steps.pkl")
    critic = model.critic.q_networks[0]
    assert isinstance(critic, Critic)
    meta = CriticMeta(
        n_max=n_max, n_features=n_features, hidden=critic.hidden, activation=critic.activation,
        feature_names=tuple(_env_attr(vec, "feature_names", [f"f{j}" for j in range(n_features)])),
        command=command or " ".join(shlex.quote(a) for a in sys.argv),
        seed=seed, removal_mode=removal_mode or str(_env_attr(vec, "removal_mode", "unknown")),
        gamma=float(model.gamma), steps=int(model.num_timesteps),
        extra={"n_envs": n_envs, "tau_softmax": tau_softmax, "batch_size": batch_size, "backend": backend,
               "wall_time_s": round(time.perf_counter() - t0, 1), "resumed_from": str(resume_from or ""),
               "init_critic": str(init_critic or ""), "commit": commit},
    )
    vec.close()
    return save_critic(out, critic, meta)

"""Training of the SAC + HER baseline (`policies.her`) on `policies.her_env.GoalRemovalEnv`.

`train_her` runs `policies.sac.RemovalSAC` (one-hot slot actions) with `GoalSlotPolicy` and
`SuccessDoneHerBuffer` on one env (SB3's HER buffer samples per env; one core here), saves
checkpoints (model + replay buffer) every ``checkpoint_every`` steps, can resume from one, logs
to ``log_dir/progress*.csv`` (episode reward, ``rollout/success_rate`` = the target removed
within the cap, losses), shows a tqdm bar with the recent success rate, and exports the actor
to ``out`` (.pt + .json with the command, seed, steps, wall time). `plot_her_training` draws
episode reward, success rate and episode length against env steps.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.logger import CSVOutputFormat, Logger
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv
from tqdm import tqdm

from policies.her import GoalSlotActor, GoalSlotPolicy, SuccessDoneHerBuffer, policy_kwargs, save_her_actor
from policies.sac import RemovalSAC, resume
from policies.weights import code_commit
from twin.errors import UsageError


class _Progress(BaseCallback):
    def __init__(self, total: int, enabled: bool) -> None:
        super().__init__()
        self.total, self.enabled = total, enabled
        self.bar: Any = None

    def _on_training_start(self) -> None:
        self.bar = tqdm(total=self.total, initial=self.num_timesteps, disable=not self.enabled, desc="SAC+HER",
                        unit="step")

    def _on_step(self) -> bool:
        self.bar.update(1)
        buf = getattr(self.model, "ep_success_buffer", None)
        if buf and self.num_timesteps % 50 == 0:
            self.bar.set_postfix(success=f"{np.mean(buf):.2f}")
        return True

    def _on_training_end(self) -> None:
        self.bar.close()


def train_her(env_fn: Callable[[], gym.Env], steps: int, seed: int = 0, out: str | Path = "sac_her.pt",
              checkpoint_every: int = 1000, resume_from: str | Path | None = None,
              log_dir: str | Path = "runs/train_her", progress: bool = True, *, gamma: float = 0.95,
              hidden: tuple[int, ...] = (256, 256), goal_dim: int = 32, enc_hidden: int = 64,
              learning_rate: float = 3e-4, batch_size: int = 256, learning_starts: int = 200,
              n_sampled_goal: int = 4, tau_softmax: float = 0.1, ent_coef: str = "auto_0.01", command: str = "",
              removal_mode: str = "unknown",
              torch_threads: int = 1) -> Path:
    """Train for ``steps`` env steps in total (a resumed run continues to that total); returns ``out``.
    ``ent_coef`` "auto_0.01": SAC's automatic temperature, started at 0.01 rather than 1 — the
    log-density of 40 slot scores is ~−50, so at α ≳ 0.1 the entropy bonus swamps the −1
    per-step reward (only the argmax of the scores matters to the env)."""
    if steps < 1 or checkpoint_every < 1:
        raise UsageError(f"steps and checkpoint_every must be >= 1, got {steps}, {checkpoint_every}")
    torch.set_num_threads(torch_threads)
    t0, commit = time.perf_counter(), code_commit()  # the code this run starts from
    log_dir = Path(log_dir)
    ckpt_dir = log_dir / "checkpoints"
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    vec = DummyVecEnv([lambda: Monitor(env_fn())])
    space = vec.observation_space
    if not isinstance(space, gym.spaces.Dict) or "desired_goal" not in space.spaces:
        raise UsageError(f"SAC+HER needs a goal env (Dict observation with desired_goal), got {space}")
    state_shape = space["observation"].shape
    assert state_shape is not None
    n_max, n_cols = int(state_shape[0]), int(state_shape[1])
    if resume_from is not None:
        model, csv_name = resume(resume_from, vec)
    else:
        model = RemovalSAC(
            GoalSlotPolicy, vec, gamma=gamma, learning_rate=learning_rate, batch_size=batch_size,
            buffer_size=max(steps, batch_size), learning_starts=learning_starts, seed=seed, device="cpu",
            ent_coef=ent_coef, replay_buffer_class=SuccessDoneHerBuffer,
            replay_buffer_kwargs={"n_sampled_goal": n_sampled_goal, "goal_selection_strategy": "future",
                                  "copy_info_dict": True},
            policy_kwargs=policy_kwargs(hidden, goal_dim, enc_hidden, tau_softmax),
        )
        csv_name = "progress.csv"
    model.set_logger(Logger(str(log_dir), [CSVOutputFormat(str(log_dir / csv_name))]))
    callbacks = CallbackList([
        CheckpointCallback(checkpoint_every, str(ckpt_dir), name_prefix="sac_her", save_replay_buffer=True),
        _Progress(steps, progress),
    ])
    remaining = steps - model.num_timesteps
    if remaining > 0:
        model.learn(remaining, callback=callbacks, reset_num_timesteps=resume_from is None, log_interval=4)
    model.save(ckpt_dir / f"sac_her_{model.num_timesteps}_steps.zip")
    model.save_replay_buffer(ckpt_dir / f"sac_her_replay_buffer_{model.num_timesteps}_steps.pkl")
    actor = model.actor
    assert isinstance(actor, GoalSlotActor)
    success = list(model.ep_success_buffer or [])
    meta = {
        "n_max": n_max, "n_cols": n_cols, "hidden": list(hidden), "goal_dim": goal_dim, "enc_hidden": enc_hidden,
        "tau_softmax": tau_softmax, "command": command, "seed": seed, "removal_mode": removal_mode,
        "gamma": float(model.gamma), "steps": int(model.num_timesteps), "batch_size": batch_size,
        "learning_rate": learning_rate, "ent_coef": ent_coef, "learning_starts": learning_starts,
        "n_sampled_goal": n_sampled_goal,
        "disturbance_weight": float(vec.get_attr("disturbance_weight", indices=[0])[0]),
        "wall_time_s": round(time.perf_counter() - t0, 1), "torch_threads": torch_threads, "commit": commit,
        "train_success_rate_last_episodes": round(float(np.mean(success)), 3) if success else None,
    }
    vec.close()
    return save_her_actor(out, actor, meta)


def plot_her_training(log_dir: str | Path, png: str | Path, title: str = "SAC+HER") -> Path:
    """Episode reward, success rate and episode length (removals) from SB3's progress CSVs."""
    from policies.plots import plot_progress

    panels = (("rollout/ep_rew_mean", "episode reward (mean of 100)"),
              ("rollout/success_rate", "target removed within the cap"),
              ("rollout/ep_len_mean", "episode length = removals (mean)"))
    return plot_progress(Path(log_dir), Path(png), panels, title)

"""Supervised critic training on dense labels (`twin.rl.label_store`), for either architecture.

Targets per state (N states, n_max slots):

* ``Q``: the labelled reward ``r_i = −O_d − 0.1·D_total − penalty·[failed]`` for every graspable
  object, and ``−penalty`` for every present object the skill cannot grasp (what `clutternav
  critic-eval` charges such an object);
* ``E`` (set critic with the exposure head): ``progress_i``, the drop of the target's occlusion
  when ``i`` is removed, for every labelled object.

Loss (mean over a batch of states)::

    L = Huber_δ(Q − r) + w_rank · mean_{r_i > r_j + tie} softplus(−(Q_i − Q_j) / τ) + w_x · Huber_δ(E − progress)

the ranking term over pairs of supervised slots of the same state. The states are split by
scene (a scene's states never straddle train and validation): ``val_share`` of the scenes are
held out, the weights with the lowest validation loss are kept. Seeded: the split, the batches
and the initial weights come from ``seed``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import nn

from policies.critic import Critic
from policies.set_critic import SetCritic
from twin.errors import UsageError
from twin.rl.label_store import LabelSet

ARCH_NAMES = ("mlp", "set")


@dataclass(frozen=True)
class TrainConfig:
    arch: str = "set"
    epochs: int = 60
    batch: int = 64
    lr: float = 1e-3
    weight_decay: float = 1e-4
    huber: float = 0.5
    rank_weight: float = 0.5
    rank_tau: float = 0.05
    tie: float = 0.005  # reward units: pairs closer than this are ties
    exposure_weight: float = 0.5
    failure_penalty: float = 1.0
    val_share: float = 0.15
    seed: int = 0
    hidden: tuple[int, int] = (256, 256)  # mlp
    set_config: dict[str, Any] = field(default_factory=dict)  # set: d_model, heads, layers, ff, exposure

    def __post_init__(self) -> None:
        if self.arch not in ARCH_NAMES:
            raise UsageError(f"unknown critic architecture {self.arch!r}; allowed: {', '.join(ARCH_NAMES)}")
        if self.epochs < 1 or self.batch < 1 or not (self.lr > 0 and math.isfinite(self.lr)):
            raise UsageError(f"epochs and batch must be >= 1 and lr > 0, got {self.epochs}, {self.batch}, {self.lr}")
        if not 0.0 < self.val_share < 0.9:
            raise UsageError(f"val_share must be in (0, 0.9), got {self.val_share}")


def targets(ls: LabelSet, penalty: float) -> tuple[np.ndarray, np.ndarray]:
    """(Q targets, supervised mask), each (N, n_max) (see the module docstring)."""
    infeasible = ls.valid & ~ls.graspable
    q = np.where(ls.labelled, ls.reward, np.where(infeasible, -penalty, 0.0)).astype(np.float32)
    return q, ls.labelled | infeasible


def split_scenes(ls: LabelSet, share: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Boolean (train, val) masks over states, drawing ``share`` of each scenario's scenes for val."""
    rng = np.random.default_rng(seed)
    val = np.zeros(len(ls), bool)
    for s in sorted(set(ls.scenario.tolist())):
        scenes = np.unique(ls.scene[ls.scenario == s])
        k = max(1, round(share * len(scenes))) if len(scenes) > 1 else 0
        for sc in rng.permutation(scenes)[:k]:
            val |= ls.scene == sc
    return ~val, val


def build(cfg: TrainConfig, n_max: int, n_features: int) -> Any:
    """A fresh critic of ``cfg.arch`` (seeded by the caller)."""
    if cfg.arch == "mlp":
        return Critic(n_max, n_features, cfg.hidden)
    return SetCritic(n_max, n_features, **cfg.set_config)


def _huber(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, delta: float) -> torch.Tensor:
    err = torch.nn.functional.huber_loss(torch.where(mask, pred, target), target, reduction="none", delta=delta)
    return (err * mask).sum() / mask.sum().clamp(min=1)


def _rank(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, tie: float, tau: float) -> torch.Tensor:
    better = (target[:, :, None] > target[:, None, :] + tie) & mask[:, :, None] & mask[:, None, :]
    p = torch.where(mask, pred, torch.zeros_like(pred))
    diff = (p[:, :, None] - p[:, None, :]) / tau
    loss = torch.nn.functional.softplus(-diff)
    return (loss * better).sum() / better.sum().clamp(min=1)


def goal_of(ls: LabelSet) -> np.ndarray:
    """(N, n_max, G) goal features of every state (`twin.rl.goal`), from the labels' true boxes."""
    from twin.geometry.box import Box
    from twin.rl.goal import GOAL_NAMES, goal_features

    out = np.zeros((*ls.valid.shape, len(GOAL_NAMES)), np.float32)
    for i in range(len(ls)):
        boxes = [Box(f"s{k}", ls.pos[i, k].astype(float), ls.size[i, k].astype(float), ls.quat[i, k].astype(float))
                 if ls.valid[i, k] else None for k in range(ls.valid.shape[1])]
        out[i] = goal_features(boxes, int(ls.target_slot[i]))
    return out


def batch_loss(model: Any, cfg: TrainConfig, obs: torch.Tensor, q_t: torch.Tensor, q_m: torch.Tensor,
               x_t: torch.Tensor, x_m: torch.Tensor, tgt: torch.Tensor, goal: torch.Tensor | None = None
               ) -> tuple[torch.Tensor, dict[str, float]]:
    q = model.q_all(obs)
    q = torch.where(torch.isfinite(q), q, torch.zeros_like(q))
    parts = {"q": _huber(q, q_t, q_m, cfg.huber), "rank": _rank(q, q_t, q_m, cfg.tie, cfg.rank_tau)}
    loss = parts["q"] + cfg.rank_weight * parts["rank"]
    if getattr(model, "x_head", None) is not None and bool(x_m.any()):
        e = model.exposure_all(obs, tgt.clamp(min=0), goal if getattr(model, "goal_dim", 0) else None)
        e = torch.where(torch.isfinite(e), e, torch.zeros_like(e))
        parts["exposure"] = _huber(e, x_t, x_m, cfg.huber)
        loss = loss + cfg.exposure_weight * parts["exposure"]
    return loss, {k: float(v.detach()) for k, v in parts.items()}


def train(ls: LabelSet, cfg: TrainConfig, on_epoch: Callable[[int, dict[str, float]], None] | None = None
          ) -> tuple[Any, list[dict[str, float]], dict[str, Any]]:
    """Train a critic on ``ls``; returns (the best critic by validation loss, the per-epoch curve,
    facts for the metadata: split sizes, best epoch, wall time)."""
    if len(ls) < 2:
        raise UsageError(f"labels hold {len(ls)} state(s); at least 2 (from 2 scenes) are needed to train")
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    n_max, cols = ls.obs.shape[1], ls.obs.shape[2]
    model = build(cfg, n_max, cols - 1)
    q_np, qm_np = targets(ls, cfg.failure_penalty)
    xm_np = ls.labelled & (ls.target_slot[:, None] >= 0)
    tr, va = split_scenes(ls, cfg.val_share, cfg.seed)
    if not tr.any() or not va.any():
        raise UsageError("labels from a single scene cannot be split into training and validation scenes")
    goal = goal_of(ls) if getattr(model, "goal_dim", 0) else np.zeros((len(ls), 1, 1), np.float32)
    t = {k: torch.as_tensor(v) for k, v in {"obs": ls.obs, "q": q_np, "qm": qm_np, "x": ls.progress,
                                            "xm": xm_np, "tgt": ls.target_slot, "goal": goal}.items()}
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    tr_idx, va_idx = np.flatnonzero(tr), np.flatnonzero(va)
    steps = cfg.epochs * math.ceil(len(tr_idx) / cfg.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=max(steps, 1))
    curve: list[dict[str, float]] = []
    best: tuple[float, int, dict[str, torch.Tensor]] = (math.inf, -1, {})
    t0 = time.perf_counter()

    def run(idx: np.ndarray, learn: bool) -> dict[str, float]:
        total: dict[str, float] = {}
        n = 0
        for start in range(0, len(idx), cfg.batch):
            b = torch.as_tensor(idx[start: start + cfg.batch])
            with torch.set_grad_enabled(learn):
                loss, parts = batch_loss(model, cfg, t["obs"][b], t["q"][b], t["qm"][b], t["x"][b], t["xm"][b],
                                         t["tgt"][b], t["goal"][b])
            if learn:
                opt.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(model.parameters(), 1.0)
                opt.step()
                sched.step()
            for k, v in {"loss": float(loss.detach()), **parts}.items():
                total[k] = total.get(k, 0.0) + v * len(b)
            n += len(b)
        return {k: v / max(n, 1) for k, v in total.items()}

    for epoch in range(cfg.epochs):
        model.train()
        train_loss = run(rng.permutation(tr_idx), True)
        model.eval()
        val_loss = run(va_idx, False)
        row = {"epoch": epoch + 1, **{f"train_{k}": v for k, v in train_loss.items()},
               **{f"val_{k}": v for k, v in val_loss.items()}}
        curve.append(row)
        if on_epoch is not None:
            on_epoch(epoch + 1, row)
        if val_loss["loss"] < best[0]:
            best = (val_loss["loss"], epoch + 1, {k: v.detach().clone() for k, v in model.state_dict().items()})
    model.load_state_dict(best[2])
    model.eval()
    facts = {"train_states": int(tr.sum()), "val_states": int(va.sum()), "best_epoch": best[1],
             "best_val_loss": best[0], "wall_time_s": round(time.perf_counter() - t0, 1),
             "val_scenes": sorted({ls.files[int(s)].rsplit("/", 1)[-1] for s in np.unique(ls.scene[va])})}
    return model, curve, facts


def ranking(model: Any, ls: LabelSet, penalty: float = 1.0) -> dict[str, dict[str, float | None]]:
    """Per scenario: mean Spearman ρ of Q against the targets over supervised slots, and over
    labelled (graspable) slots only, per state with ≥ 3 slots and untied targets (None: no such
    state)."""
    from scipy.stats import spearmanr

    q_t, q_m = targets(ls, penalty)
    with torch.no_grad():
        q = model.q_all(torch.as_tensor(ls.obs)).numpy()
    out: dict[str, dict[str, float | None]] = {}
    for s in sorted(set(ls.scenario.tolist())):
        rho: dict[str, list[float]] = {"all": [], "graspable": []}
        for i in np.flatnonzero(ls.scenario == s):
            for key, m in (("all", q_m[i]), ("graspable", ls.labelled[i])):
                if m.sum() >= 3 and np.ptp(q_t[i][m]) > 1e-3:
                    r = spearmanr(q[i][m], q_t[i][m]).statistic
                    if np.isfinite(r):
                        rho[key].append(float(r))
        out[s] = {k: float(np.mean(v)) if v else None for k, v in rho.items()}
    return out

"""Fine-tune a critic on logged physical removals (a `twin.dataset` of an emulated or real cell).

An episode log holds one measured removal per visited state — the object the policy chose —
not the dense labels of every graspable object (`policies.label_train`). Each removal gives

    r = −O_d − 0.1·D_total − penalty·[failed]          (the labels' reward, `twin.rl.label_store`)

for its chosen slot c of its state s (the observation in the critic's feature set). Starting
from a critic trained on the twin (Q₀, frozen copy), the loss over a batch of removals is

    L = Huber_δ(Q(s)_c − r) + w_a · mean_{i valid, i ≠ c} (Q(s)_i − Q₀(s)_i)²

the anchor keeping the twin's ranking where the cell measured nothing (a single label per state
cannot teach a ranking; without the anchor every other object's Q drifts with the shared
encoder). Only Q is trained (the logs do not measure the target's occlusion: the exposure head
is left as it was). Held out: ``val_share`` of the *episodes* (a state never straddles the
split), at least one; the weights with the lowest held-out Huber loss are kept, epoch 0 being
the start critic itself (so a fine-tune that does not help returns the start). Seeded: the
split, the batches (``numpy.random.default_rng(seed)``, ``torch.manual_seed(seed)``).
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from twin.errors import UsageError


@dataclass(frozen=True)
class FinetuneConfig:
    epochs: int = 30
    batch: int = 32
    lr: float = 3e-4
    weight_decay: float = 1e-4
    huber: float = 0.5
    anchor: float = 1.0
    failure_penalty: float = 1.0
    val_share: float = 0.2
    seed: int = 0

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch < 1 or not (self.lr > 0 and math.isfinite(self.lr)):
            raise UsageError(f"epochs and batch must be >= 1 and lr > 0, got {self.epochs}, {self.batch}, {self.lr}")
        if not 0.0 < self.val_share < 0.9:
            raise UsageError(f"val_share must be in (0, 0.9), got {self.val_share}")


@dataclass
class LoggedRemovals:
    """R removals: ``obs`` (R, n_max, F+1) float32, ``slot`` (R,), ``reward`` (R,) float32,
    ``episode`` (R,) (the dataset's episode index), ``source`` (R,) the cell kinds."""

    obs: np.ndarray
    slot: np.ndarray
    reward: np.ndarray
    episode: np.ndarray
    source: np.ndarray

    def __len__(self) -> int:
        return len(self.slot)


def logged_removals(episodes: list[Any], feature_set: str, penalty: float = 1.0, weight: float = 0.1,
                    sources: tuple[str, ...] = ("emulated", "real")) -> LoggedRemovals:
    """The removals of ``episodes`` (`twin.dataset.capture.Episode`) recorded on a cell of
    ``sources``, in ``feature_set``."""
    rows = [(i, r) for i, e in enumerate(episodes) for r in e.removals if r.source in sources]
    if not rows:
        raise UsageError(f"the datasets hold no removals logged on a cell of kind {', '.join(sources)}")
    return LoggedRemovals(
        obs=np.stack([r.features[feature_set] for _, r in rows]).astype(np.float32),
        slot=np.array([r.slot for _, r in rows]),
        reward=np.array([-r.moved - weight * r.disturbance_m - penalty * (not r.success) for _, r in rows],
                        np.float32),
        episode=np.array([i for i, _ in rows]), source=np.array([r.source for _, r in rows]))


def split_episodes(data: LoggedRemovals, share: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Boolean (train, val) masks over removals, ``share`` of the episodes (at least one) held out."""
    eps = np.unique(data.episode)
    if len(eps) < 2:
        raise UsageError(f"fine-tuning holds out whole episodes: at least 2 are needed, the data has {len(eps)}")
    k = min(max(1, round(share * len(eps))), len(eps) - 1)
    val_eps = np.random.default_rng(seed).permutation(eps)[:k]
    val = np.isin(data.episode, val_eps)
    return ~val, val


def _q(model: Any, obs: torch.Tensor) -> torch.Tensor:
    q = model.q_all(obs)
    return torch.where(torch.isfinite(q), q, torch.zeros_like(q))


def finetune(start: Any, data: LoggedRemovals, cfg: FinetuneConfig,
             on_epoch: Callable[[int, dict[str, float]], None] | None = None
             ) -> tuple[Any, list[dict[str, float]], dict[str, Any]]:
    """Fine-tune a copy of ``start`` on ``data``; returns (the best critic by held-out loss, the
    curve — row 0 the start critic —, facts: split sizes, best epoch, wall time)."""
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    tr, va = split_episodes(data, cfg.val_share, cfg.seed)
    model, anchor = copy.deepcopy(start), copy.deepcopy(start)
    anchor.eval()
    obs, slot, rew = (torch.as_tensor(a) for a in (data.obs, data.slot, data.reward))
    with torch.no_grad():
        q0 = _q(anchor, obs)
    valid = obs[..., -1] > 0.5
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)

    def loss_of(idx: np.ndarray, learn: bool) -> dict[str, float]:
        tot = {"loss": 0.0, "huber": 0.0, "anchor": 0.0}
        for s in range(0, len(idx), cfg.batch):
            b = torch.as_tensor(idx[s: s + cfg.batch])
            with torch.set_grad_enabled(learn):
                q = _q(model, obs[b])
                chosen = q[torch.arange(len(b)), slot[b]]
                hub = torch.nn.functional.huber_loss(chosen, rew[b], delta=cfg.huber)
                other = valid[b].clone()
                other[torch.arange(len(b)), slot[b]] = False
                anc = ((q - q0[b]) ** 2 * other).sum() / other.sum().clamp(min=1)
                loss = hub + cfg.anchor * anc
            if learn:
                opt.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
                opt.step()
            for k, v in (("loss", loss), ("huber", hub), ("anchor", anc)):
                tot[k] += float(v.detach()) * len(b)
        return {k: v / max(len(idx), 1) for k, v in tot.items()}

    tr_idx, va_idx = np.flatnonzero(tr), np.flatnonzero(va)
    t0 = time.perf_counter()
    model.eval()
    first = {"epoch": 0, **{f"train_{k}": v for k, v in loss_of(tr_idx, False).items()},
             **{f"val_{k}": v for k, v in loss_of(va_idx, False).items()}}
    curve = [first]
    best = (first["val_huber"], 0, copy.deepcopy(model.state_dict()))
    for epoch in range(1, cfg.epochs + 1):
        model.train()
        train = loss_of(rng.permutation(tr_idx), True)
        model.eval()
        val = loss_of(va_idx, False)
        row = {"epoch": epoch, **{f"train_{k}": v for k, v in train.items()}, **{f"val_{k}": v for k, v in val.items()}}
        curve.append(row)
        if on_epoch is not None:
            on_epoch(epoch, row)
        if val["huber"] < best[0]:
            best = (val["huber"], epoch, copy.deepcopy(model.state_dict()))
    model.load_state_dict(best[2])
    model.eval()
    facts = {"train_removals": int(tr.sum()), "val_removals": int(va.sum()),
             "train_episodes": len(np.unique(data.episode[tr])), "val_episodes": len(np.unique(data.episode[va])),
             "best_epoch": best[1], "best_val_huber": best[0], "start_val_huber": first["val_huber"],
             "wall_time_s": round(time.perf_counter() - t0, 1)}
    return model, curve, facts


def spearman_logged(model: Any, data: LoggedRemovals) -> float | None:
    """Spearman ρ between the critic's Q of the chosen object and its measured reward, pooled
    over ``data``'s removals (None with fewer than 3 or no spread)."""
    from scipy.stats import spearmanr

    if len(data) < 3 or np.ptp(data.reward) < 1e-6:
        return None
    with torch.no_grad():
        q = _q(model, torch.as_tensor(data.obs)).numpy()[np.arange(len(data)), data.slot]
    r = spearmanr(q, data.reward).statistic
    return float(r) if np.isfinite(r) else None

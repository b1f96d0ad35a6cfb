"""The set critic: objects as tokens, self-attention across them, a removability Q per object.

Input: the same padded state as the paper's MLP (`policies.critic`), ``s`` (n_max, F+1) with the
validity mask ``m`` in the last column. Each row is a token; nothing depends on its slot:

    x_i    = φ(W_e s_i + b_e)                                       (shared per-object encoder)
    x      ← x + MHA(LN(x)),   x ← x + FF(LN(x))                    (L pre-norm blocks)
    MHA:   softmax_j( q_i·k_j / √d_h + log m_j ) v_j                 (soft mask: key j weighs m_j)
    Q_i    = w_qᵀ φ(W_q LN(x_i) + b_q) + c_q                         (per-object head)
    E_i|t  = w_eᵀ φ(W_x [h_i; h_t; h_i ⊙ h_t; g_i] + b_x) + c_e,  h = LN(x)   (exposure head, optional)

Permutation-equivariant: permuting the rows of ``s`` permutes ``Q`` (and every gradient) the
same way. A padded row (m = 0) gets ``log m = −∞`` as a key, so it changes no other token at
all, and its own Q is set to −∞ (as the MLP's). The mask enters the attention as a weight, not a switch:
on the planner's integrated-gradient path, where a row is scaled by α (``s_base`` = the row
zeroed), the object fades out continuously (weight α), so ∂Q_t/∂s_i exists along the whole path
and the integral measures what removing ``i`` does to the target's Q.

``E_i|t`` (trained on the dense labels' ``progress``: how much removing ``i`` lowers the target's
occlusion) is the goal-conditioned part; the encoder and Q stay goal-agnostic as in the paper.
``g_i`` are the goal features of `twin.rl.goal` (how object i stands to the target: covers it,
blocks it, stands where a finger must go, …), when the head was built with ``goal_dim > 0``.

`row_gradients` has the MLP's signature, so `policies.planner.plan` works unchanged; it batches
the len(rows)·K interpolated states through one forward and one backward pass.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import nn

from twin.errors import UsageError

MASK_FLOOR = 1e-12  # clamp under the log: a mask of exactly 0 is −∞ (padding), above it the log is smooth


class Block(nn.Module):
    """One pre-norm transformer block with the soft key mask."""

    def __init__(self, d: int, heads: int, ff: int, dropout: float = 0.0) -> None:
        super().__init__()
        self.heads, self.dh = heads, d // heads
        self.ln1, self.ln2 = nn.LayerNorm(d), nn.LayerNorm(d)
        self.qkv = nn.Linear(d, 3 * d)
        self.out = nn.Linear(d, d)
        self.ff = nn.Sequential(nn.Linear(d, ff), nn.GELU(), nn.Dropout(dropout), nn.Linear(ff, d))
        self.drop = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor, log_m: torch.Tensor) -> torch.Tensor:
        """x (B, n, d), log_m (B, n) -> (B, n, d)."""
        b, n, d = x.shape
        q, k, v = self.qkv(self.ln1(x)).reshape(b, n, 3, self.heads, self.dh).permute(2, 0, 3, 1, 4)
        att = q @ k.transpose(-1, -2) / math.sqrt(self.dh) + log_m[:, None, None, :]
        y = (att.softmax(-1) @ v).transpose(1, 2).reshape(b, n, d)
        x = x + self.drop(self.out(y))
        return x + self.drop(self.ff(self.ln2(x)))


class SetCritic(nn.Module):
    """Q per object from a set of object tokens (see the module docstring).

    Args:
        n_max: slots of the state.
        n_features: F, features per object (the state has F + 1 columns, the mask last).
        d_model: token width.
        heads: attention heads (must divide ``d_model``).
        layers: transformer blocks.
        ff: hidden width of each block's feed-forward layer.
        exposure: with the goal-conditioned exposure head.
        goal_dim: goal features per object the exposure head reads (0: none).
        dropout: dropout rate inside the blocks while training (0 at evaluation, `eval()`).
    """

    arch = "set"

    def __init__(self, n_max: int, n_features: int, d_model: int = 64, heads: int = 4, layers: int = 2,
                 ff: int = 128, exposure: bool = True, goal_dim: int = 0, dropout: float = 0.0) -> None:
        super().__init__()
        if n_max < 1 or n_features < 1:
            raise UsageError(f"set critic needs n_max >= 1 and n_features >= 1, got {n_max}, {n_features}")
        if not 0.0 <= dropout < 1.0:
            raise UsageError(f"set critic dropout must be in [0, 1), got {dropout}")
        if d_model < 1 or heads < 1 or d_model % heads or layers < 1 or ff < 1:
            raise UsageError(f"set critic needs d_model divisible by heads, layers >= 1, ff >= 1; got d_model "
                             f"{d_model}, heads {heads}, layers {layers}, ff {ff}")
        self.n_max, self.n_features = int(n_max), int(n_features)
        self.d_model, self.heads, self.layers, self.ff = int(d_model), int(heads), int(layers), int(ff)
        self.has_exposure, self.goal_dim, self.dropout = bool(exposure), int(goal_dim), float(dropout)
        self.feature_set: str | None = "extended"
        self.embed = nn.Sequential(nn.Linear(self.n_features + 1, d_model), nn.GELU(), nn.Linear(d_model, d_model))
        self.blocks = nn.ModuleList(Block(d_model, heads, ff, dropout) for _ in range(layers))
        self.norm = nn.LayerNorm(d_model)
        self.q_head = nn.Sequential(nn.Linear(d_model, d_model), nn.GELU(), nn.Linear(d_model, 1))
        self.x_head = (nn.Sequential(nn.Linear(3 * d_model + self.goal_dim, d_model), nn.GELU(),
                                     nn.Linear(d_model, 1)) if exposure else None)

    def config(self) -> dict[str, Any]:
        """The constructor's arguments (stored with the weights)."""
        return {"d_model": self.d_model, "heads": self.heads, "layers": self.layers, "ff": self.ff,
                "exposure": self.has_exposure, "goal_dim": self.goal_dim, "dropout": self.dropout}

    def _check(self, state: torch.Tensor) -> torch.Tensor:
        batch = state.unsqueeze(0) if state.dim() == 2 else state
        if batch.dim() != 3 or batch.shape[1:] != (self.n_max, self.n_features + 1):
            raise UsageError(f"set critic needs a state of shape ({self.n_max}, {self.n_features + 1}) or "
                             f"(B, {self.n_max}, {self.n_features + 1}), got {tuple(state.shape)}")
        return batch

    def encode(self, batch: torch.Tensor) -> torch.Tensor:
        """Token states h (B, n, d) of a batch (B, n, F+1)."""
        mask = batch[..., -1]
        log_m = torch.where(mask > 0, torch.log(mask.clamp(min=MASK_FLOOR)), float("-inf"))
        empty = ~(mask > 0).any(-1, keepdim=True)  # no object at all: any finite weights (all masked anyway)
        log_m = torch.where(empty, torch.zeros_like(log_m), log_m)
        x = self.embed(batch)
        for blk in self.blocks:
            x = blk(x, log_m)
        return self.norm(x)

    def _q(self, h: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        q = self.q_head(h).squeeze(-1)
        return torch.where(valid, q, torch.full_like(q, float("-inf")))

    def q_all(self, state: torch.Tensor) -> torch.Tensor:
        """Q for every slot: (n_max,) or (B, n_max); −∞ where the mask is < 0.5."""
        single = state.dim() == 2
        batch = self._check(state)
        q = self._q(self.encode(batch), batch[..., -1] >= 0.5)
        return q[0] if single else q

    def q_and_exposure(self, state: torch.Tensor, target: int, goal: torch.Tensor | None = None
                       ) -> tuple[torch.Tensor, torch.Tensor]:
        """(`q_all`, `exposure_all`) of one state (n_max, F+1) from one encoding: what the exposure
        planner needs per decision."""
        batch = self._check(state)
        h = self.encode(batch)
        valid = batch[..., -1] >= 0.5
        return self._q(h, valid)[0], self._exposure(h, batch, target, goal)[0]

    def exposure_all(self, state: torch.Tensor, target: torch.Tensor | int,
                     goal: torch.Tensor | None = None) -> torch.Tensor:
        """E_i|t for every slot i (predicted drop of the target's occlusion when i is removed):
        (n_max,) or (B, n_max); −∞ where the mask is < 0.5. ``target``: slot(s), int or (B,);
        ``goal``: the goal features (n_max, goal_dim) or (B, n_max, goal_dim) when the head reads them."""
        single = state.dim() == 2
        batch = self._check(state)
        e = self._exposure(self.encode(batch), batch, target, goal)
        return e[0] if single else e

    def _exposure(self, h: torch.Tensor, batch: torch.Tensor, target: torch.Tensor | int,
                  goal: torch.Tensor | None) -> torch.Tensor:
        if self.x_head is None:
            raise UsageError("this set critic was trained without the exposure head")
        t = torch.as_tensor(target, dtype=torch.long).reshape(-1).expand(batch.shape[0])
        ht = h[torch.arange(batch.shape[0]), t][:, None, :].expand_as(h)
        parts = [h, ht, h * ht]
        if self.goal_dim:
            if goal is None:
                raise UsageError(f"this exposure head reads {self.goal_dim} goal features per object (twin.rl.goal)")
            g = goal.unsqueeze(0) if goal.dim() == 2 else goal
            if g.shape != (batch.shape[0], self.n_max, self.goal_dim):
                raise UsageError(f"goal features must have shape (B, {self.n_max}, {self.goal_dim}), "
                                 f"got {tuple(g.shape)}")
            parts.append(g.to(h.dtype))
        e = self.x_head(torch.cat(parts, dim=-1)).squeeze(-1)
        return torch.where(batch[..., -1] >= 0.5, e, torch.full_like(e, float("-inf")))

    def row_gradients(self, state: torch.Tensor, target: int, rows: torch.Tensor, alphas: torch.Tensor
                      ) -> torch.Tensor:
        """``∇_{s_r} Q(s_k^(r), e_t) · s_r`` for every row r in ``rows`` and α_k in ``alphas``,
        with ``s_k^(r)`` = ``state`` whose row r is scaled by α_k; (len(rows), K). Parameters'
        ``.grad`` are left untouched."""
        r, k = len(rows), len(alphas)
        with torch.no_grad():
            base = state.unsqueeze(0).repeat(r * k, 1, 1)
            idx = torch.arange(r * k)
            rr = rows.repeat_interleave(k)
            scale = alphas.repeat(r).to(state.dtype)
            row_vals = state[rr]
        x = (row_vals * scale[:, None]).requires_grad_(True)
        with torch.enable_grad():
            batch = base.clone()
            batch[idx, rr] = x
            h = self.encode(batch)
            q_t = self.q_head(h[:, int(target)]).sum()
            (g,) = torch.autograd.grad(q_t, x)
        return (g * row_vals).sum(-1).reshape(r, k)

    def n_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())

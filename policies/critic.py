"""The removability critic: an MLP of three linear layers, Q(s, a) -> scalar.

State ``s``: the padded feature matrix of the features module, shape ``(n_max, F + 1)`` with
values in [0, 1]; column ``F`` (the last) is the validity mask (1 = object present, 0 = removed
or absent, whose row is all zeros). Action ``a``: the one-hot ``e_i`` (``n_max``,) of the slot
removed. The network is

    h1 = φ(W1 [vec(s); a] + b1),   h2 = φ(W2 h1 + b2),   Q = w3ᵀ h2 + b3,

with φ = ReLU by default. Q is in reward units (reward ``-O_d - 0.1·D_total`` per removal, so
Q <= 0 for a perfect critic; higher means easier to remove).

`Critic.q_all` scores every slot in one batched pass. Because ``a`` enters only the first layer
linearly, ``W1 [vec(s); e_i] = W1_s vec(s) + W1_a[:, i]``: the state is multiplied once and the
n_max one-hot actions are a broadcast add, giving exactly ``forward(s, e_i)`` for all i at once.
Masked slots (mask < 0.5) are set to ``-inf`` so that no argmax can pick them; their gradient is
zero. Everything is differentiable with respect to the state (the planner needs ∂Q/∂s).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any, Protocol

import torch
from torch import nn

from twin.errors import UsageError

ACTIVATIONS: dict[str, type[nn.Module]] = {"relu": nn.ReLU, "elu": nn.ELU, "tanh": nn.Tanh}


class QCritic(Protocol):
    """What the planner, the baselines and the validation need of any critic architecture (the
    paper's MLP here, the set critic of `policies.set_critic`): Q per slot and its directional
    derivatives in the state rows, on the same padded observation."""

    n_max: int
    n_features: int
    feature_set: str | None
    arch: str

    def q_all(self, state: torch.Tensor) -> torch.Tensor: ...
    def row_gradients(self, state: torch.Tensor, target: int, rows: torch.Tensor, alphas: torch.Tensor
                      ) -> torch.Tensor: ...
    def parameters(self, recurse: bool = True) -> Iterator[nn.Parameter]: ...
    def config(self) -> dict[str, Any]: ...


class Critic(nn.Module):
    """Q(s, a) over the padded state and a slot encoding; a plain torch module (no SB3 needed).

    Args:
        n_max: number of slots (rows of the state).
        n_features: F, features per object (the state has F + 1 columns, the mask last).
        hidden: sizes of the two hidden layers (three linear layers in total).
        activation: ``"relu"``, ``"elu"`` or ``"tanh"``.
    """

    arch = "mlp"

    def __init__(
        self,
        n_max: int,
        n_features: int,
        hidden: Sequence[int] = (256, 256),
        activation: str = "relu",
    ) -> None:
        super().__init__()
        if n_max < 1 or n_features < 1:
            raise UsageError(
                f"critic needs n_max >= 1 and n_features >= 1, got {n_max}, {n_features}"
            )
        if len(hidden) != 2 or min(hidden) < 1:
            raise UsageError(f"critic hidden must be two positive sizes, got {list(hidden)}")
        if activation not in ACTIVATIONS:
            raise UsageError(f"unknown activation {activation!r}; allowed: {sorted(ACTIVATIONS)}")
        self.n_max = int(n_max)
        self.n_features = int(n_features)
        self.hidden = (int(hidden[0]), int(hidden[1]))
        self.activation = activation
        self.feature_set: str | None = "paper"  # the columns it reads (from its metadata; None: its env's own)
        self.state_dim = self.n_max * (self.n_features + 1)
        self.fc1 = nn.Linear(self.state_dim + self.n_max, self.hidden[0])
        self.fc2 = nn.Linear(self.hidden[0], self.hidden[1])
        self.fc3 = nn.Linear(self.hidden[1], 1)
        self.act = ACTIVATIONS[activation]()

    def _flat_state(self, state: torch.Tensor) -> torch.Tensor:
        """(B, n_max, F+1) or (B, state_dim) -> (B, state_dim)."""
        if state.shape[-2:] == (self.n_max, self.n_features + 1):
            return state.reshape(*state.shape[:-2], self.state_dim)
        if state.shape[-1] == self.state_dim:
            return state
        raise UsageError(
            f"critic state must have shape (..., {self.n_max}, {self.n_features + 1}) or "
            f"(..., {self.state_dim}), got {tuple(state.shape)}"
        )

    def forward(self, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Q(s, a) for a batch: state (B, n_max, F+1) or (B, state_dim), action (B, n_max) ->
        (B, 1). ``action`` should be a one-hot slot encoding (that is what the critic is trained
        on); masked slots are *not* set to -inf here."""
        flat = self._flat_state(state)
        if action.shape[-1] != self.n_max:
            raise UsageError(
                f"critic action must have {self.n_max} entries, got {tuple(action.shape)}"
            )
        x = torch.cat([flat, action.to(flat.dtype)], dim=-1)
        return self.fc3(self.act(self.fc2(self.act(self.fc1(x)))))

    def q_all(self, state: torch.Tensor) -> torch.Tensor:
        """Q(s, e_i) for every slot i in one batched pass.

        Args:
            state: (n_max, F+1) or (B, n_max, F+1).
        Returns:
            (n_max,) or (B, n_max); ``-inf`` where the mask column is < 0.5.
        """
        single = state.dim() == 2
        batch = state.unsqueeze(0) if single else state
        if batch.dim() != 3 or batch.shape[1:] != (self.n_max, self.n_features + 1):
            raise UsageError(
                f"q_all needs a state of shape ({self.n_max}, {self.n_features + 1}) or "
                f"(B, {self.n_max}, {self.n_features + 1}), got {tuple(state.shape)}"
            )
        flat = batch.reshape(batch.shape[0], self.state_dim)
        w_state = self.fc1.weight[:, : self.state_dim]  # (H1, state_dim)
        w_action = self.fc1.weight[:, self.state_dim :]  # (H1, n_max): column i = W1 e_i
        pre = flat @ w_state.T + self.fc1.bias  # (B, H1)
        pre = pre.unsqueeze(1) + w_action.T.unsqueeze(0)  # (B, n_max, H1)
        q = self.fc3(self.act(self.fc2(self.act(pre)))).squeeze(-1)  # (B, n_max)
        valid = batch[..., -1] >= 0.5
        q = torch.where(valid, q, torch.full_like(q, float("-inf")))
        return q[0] if single else q

    def row_gradients(
        self, state: torch.Tensor, target: int, rows: torch.Tensor, alphas: torch.Tensor
    ) -> torch.Tensor:
        """Directional derivatives ``∇_{s_r} Q(s_k^(r), e_t) · s_r`` for every row r in ``rows``
        and every α_k, where ``s_k^(r)`` is ``state`` (n_max, F+1) with row r scaled by α_k.

        One batched forward/backward of (len(rows)·K) inputs. Row r enters the first layer only
        through ``c_r = W1[:, block r] s_r``, so ``pre(s_k^(r)) = pre(s) − (1 − α_k) c_r`` and,
        with ``δ = ∂Q/∂pre`` at that point, ``∇_{s_r} Q · s_r = δ · c_r`` (chain rule). Returns
        (len(rows), K). Gradients are taken w.r.t. the pre-activations only: the parameters'
        ``.grad`` are left untouched.
        """
        n_cols = self.n_features + 1
        w_state = self.fc1.weight[:, : self.state_dim].reshape(-1, self.n_max, n_cols)
        with torch.no_grad():
            c = torch.einsum("hnf,nf->nh", w_state, state)[rows]  # (R, H1)
            pre_s = w_state.reshape(-1, self.state_dim) @ state.reshape(-1)
            pre0 = pre_s + self.fc1.bias + self.fc1.weight[:, self.state_dim + int(target)]
            pre = pre0 - (1.0 - alphas)[None, :, None] * c[:, None, :]  # (R, K, H1)
        pre.requires_grad_(True)
        with torch.enable_grad():
            q = self.fc3(self.act(self.fc2(self.act(pre))))  # (R, K, 1)
            (delta,) = torch.autograd.grad(q.sum(), pre)
        return (delta * c[:, None, :]).sum(-1)

    def config(self) -> dict[str, Any]:
        """The constructor's arguments beyond the state's shape (stored with the weights)."""
        return {"hidden": list(self.hidden), "activation": self.activation}

    def n_parameters(self) -> int:
        """Number of trainable parameters."""
        return sum(p.numel() for p in self.parameters())

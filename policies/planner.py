"""The ClutterNav planner: removability plus integrated-gradient influence toward the target.

Inputs per decision: the padded state ``s`` (n_max, F+1; last column the mask), the target slot
``t``, object centres ``p`` (n_max, 3) in the base frame in metres (not the normalised
features), and the removal skill's feasibility mask. With ``Q_i = Q(s, e_i)`` from the critic
(paper Sec. II.D) and, for every valid object ``i`` (the target included):

    s_base^(i)  = s with row i zeroed (mask included: "object i removed"),
    s_k^(i)     = s_base^(i) + α_k (s − s_base^(i)),     α_k ~ U(0, 1), k = 1..K (seeded),
    G_i         = exp(−λ ‖p_i − p_t‖₂) · (1/K) Σ_k ∇_{s_i} Q(s_k^(i), e_t) · (s_i − s_base,i^(i)),
    S_i         = minmax(Q)_i + minmax(|G|)_i,

min-max taken over the valid objects (a constant vector normalises to 0). The choice is the
argmax of S over valid ∩ feasible slots (lowest slot on ties). K = 5 and λ = 2 m⁻¹ as in the
paper. The α_k are shared by all objects. All n·K gradients come from one batched forward and
one backward of the critic at action ``e_t`` (`Critic.row_gradients`, which factors the first
layer so that each interpolated state costs O(H1) there instead of O(H1·n_max·(F+1))).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray

from policies.critic import QCritic
from twin.errors import UsageError

K_SAMPLES = 5
LAMBDA_PER_M = 2.0


@dataclass(frozen=True)
class PlannerDecision:
    """Per-slot arrays (n_max,), NaN where the slot holds no object.

    ``q``: removability Q_i; ``influence``: G_i (signed); ``score``: S_i in [0, 2];
    ``choice``: the slot to remove; ``alphas``: the K interpolation points used.
    """

    q: NDArray[np.float64]
    influence: NDArray[np.float64]
    score: NDArray[np.float64]
    choice: int
    target: int
    alphas: NDArray[np.float64]


def minmax(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """(x − min) / (max − min); all zeros when max == min."""
    span = float(x.max() - x.min()) if x.size else 0.0
    return (x - x.min()) / span if span > 0.0 else np.zeros_like(x)


def check_inputs(
    obs: NDArray[np.floating],
    target: int,
    positions: NDArray[np.floating],
    feasible: NDArray[np.bool_] | None,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Validate shapes and the target; return (valid, valid & feasible) masks."""
    if obs.ndim != 2 or obs.shape[1] < 2:
        raise UsageError(f"observation must be (n_max, F+1) with F >= 1, got shape {obs.shape}")
    n_max = obs.shape[0]
    if positions.shape != (n_max, 3):
        raise UsageError(f"positions must be ({n_max}, 3) in metres, got shape {positions.shape}")
    valid = obs[:, -1] >= 0.5
    if not 0 <= int(target) < n_max or not valid[int(target)]:
        allowed_slots = np.flatnonzero(valid).tolist()
        raise UsageError(f"target slot {target} must be a valid slot; valid: {allowed_slots}")
    feas = np.ones(n_max, bool) if feasible is None else np.asarray(feasible, bool)
    if feas.shape != (n_max,):
        raise UsageError(f"feasible must be a bool mask of shape ({n_max},), got {feas.shape}")
    allowed = valid & feas
    if not allowed.any():
        raise UsageError("no valid object is feasible: nothing can be removed")
    return valid, allowed


def plan(
    critic: QCritic,
    obs: NDArray[np.floating],
    target: int,
    positions: NDArray[np.floating],
    feasible: NDArray[np.bool_] | None = None,
    rng: np.random.Generator | int = 0,
    k: int = K_SAMPLES,
    lam: float = LAMBDA_PER_M,
) -> PlannerDecision:
    """One ClutterNav decision (see the module docstring for the math)."""
    obs = np.asarray(obs)
    positions = np.asarray(positions, float)
    valid, allowed = check_inputs(obs, target, positions, feasible)
    if k < 1:
        raise UsageError(f"k (interpolation samples) must be >= 1, got {k}")
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    alphas = gen.uniform(0.0, 1.0, size=k)
    dtype = next(critic.parameters()).dtype
    s = torch.as_tensor(obs, dtype=dtype)
    idx = np.flatnonzero(valid)
    n_max = obs.shape[0]

    with torch.no_grad():
        q_t = critic.q_all(s)
    rows = torch.as_tensor(idx)
    # All n·K directional derivatives ∇_{s_i} Q(s_k^(i), e_t) · (s_i − s_base,i) in one pass.
    grads = critic.row_gradients(s, int(target), rows, torch.as_tensor(alphas, dtype=dtype))
    ig = grads.mean(1).numpy()
    decay = np.exp(-lam * np.linalg.norm(positions[idx] - positions[int(target)], axis=1))

    q = np.full(n_max, np.nan)
    g = np.full(n_max, np.nan)
    score = np.full(n_max, np.nan)
    q[idx] = q_t.numpy()[idx]
    g[idx] = decay * ig
    score[idx] = minmax(q[idx]) + minmax(np.abs(g[idx]))
    choice = int(np.argmax(np.where(allowed, score, -np.inf)))
    return PlannerDecision(q, g, score, choice, int(target), alphas)


EXPOSURE_WEIGHT = 2.0  # w in S_i = minmax(Q)_i + w·minmax(E)_i: progress first, Q among equals (docs/critic.md)


def plan_exposure(
    critic: QCritic,
    obs: NDArray[np.floating],
    target: int,
    positions: NDArray[np.floating],
    feasible: NDArray[np.bool_] | None = None,
    weight: float = EXPOSURE_WEIGHT,
    goal: NDArray[np.floating] | None = None,
) -> PlannerDecision:
    """The exposure variant (``clutternav_exposure``): the paper's normalised removability plus
    the critic's exposure head instead of the integrated gradients,

        S_i = minmax(Q)_i + w · minmax(E_i|t),

    with ``E_i|t`` the predicted drop of the target's occlusion when object i is removed
    (`policies.set_critic.SetCritic.exposure_all`, trained on the dense labels), min-max over the
    valid objects as in `plan`; a feasible target is taken at once (nothing else ends the
    episode sooner). ``goal``: the goal features (n_max, G) of `twin.rl.goal`, for a head that
    reads them. One forward pass of the critic: no gradients."""
    obs = np.asarray(obs)
    valid, allowed = check_inputs(obs, target, np.asarray(positions, float), feasible)
    both = getattr(critic, "q_and_exposure", None)
    if both is None or getattr(critic, "x_head", None) is None:
        raise UsageError("the exposure planner needs a set critic with an exposure head (clutternav train "
                         "--from-labels DIR --arch set)")
    if not (np.isfinite(weight) and weight >= 0):
        raise UsageError(f"exposure weight must be a finite number >= 0, got {weight!r}")
    dtype = next(critic.parameters()).dtype
    s = torch.as_tensor(obs, dtype=dtype)
    with torch.no_grad():
        g = None if goal is None else torch.as_tensor(np.asarray(goal), dtype=dtype)
        q_e = both(s, int(target), g)
        q_t, e_t = q_e[0].numpy(), q_e[1].numpy()
    idx = np.flatnonzero(valid)
    q, e, score = (np.full(obs.shape[0], np.nan) for _ in range(3))
    q[idx], e[idx] = q_t[idx], e_t[idx]
    score[idx] = minmax(q[idx]) + weight * minmax(e[idx])
    choice = int(target) if allowed[int(target)] else int(np.argmax(np.where(allowed, score, -np.inf)))
    return PlannerDecision(q, e, score, choice, int(target), np.zeros(0))

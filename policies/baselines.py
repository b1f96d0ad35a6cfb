"""The policies' array core: plain callables sharing one signature with the ClutterNav planner.

    slot_policy(obs, target, boxes, feasible, rng) -> slot

A `SlotPolicy` is a pure function on arrays (testable without a scene); the episode runner calls
the one policy type of the project, `twin.rl.episode.Policy` (an `Observation` in, a slot out),
and `policies.registry.as_episode_policy` turns a `SlotPolicy` into one.

``obs``: padded state (n_max, F+1), last column the mask; ``target``: target slot; ``boxes``:
`SlotBoxes` with per-slot centres ``pos`` (n_max, 3) in the base frame (m), full extents
``size`` (n_max, 3) along the box axes (m) and ``yaw`` (n_max,) about base z (rad); ``feasible``:
bool (n_max,) from the removal skill, or None for all; ``rng``: numpy Generator. The returned
slot is always valid (mask 1) and feasible.

* `RandomPolicy`: uniform over valid ∩ feasible.
* `ConservativePolicy`: argmax Q(s, e_i) (goal-agnostic, safest removal first).
* `GeometricPolicy`: occlusion heuristic. Object j *covers* object i when j's centre is higher
  than i's top minus ``tol`` and their yaw-rotated footprints (inflated by ``margin``) overlap
  (separating-axis test on the two rectangles). The blockers are the transitive closure of
  "covers the target" (what rests on a blocker blocks too); remove the highest feasible blocker
  (by top z) first, then the target; if neither is feasible, the highest feasible object.
* `ClutterNavPolicy`: the planner (`policies.planner.plan`).
* `ExposurePolicy`: the planner's exposure variant (`policies.planner.plan_exposure`): the
  set critic's exposure head in place of the integrated gradients.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch
from numpy.typing import NDArray

from policies.critic import QCritic
from policies.planner import (
    EXPOSURE_WEIGHT,
    K_SAMPLES,
    LAMBDA_PER_M,
    PlannerDecision,
    check_inputs,
    plan,
    plan_exposure,
)
from twin.errors import UsageError
from twin.geometry.box import Box

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SlotBoxes:
    """Per-slot box geometry in the base frame: ``pos`` (n_max, 3) m, ``size`` (n_max, 3) m
    full extents, ``yaw`` (n_max,) rad, ``quat`` (n_max, 4) (w, x, y, z) when known. Empty slots
    may hold anything (they are masked); ``valid`` (n_max,) which slots hold a box."""

    pos: FloatArray
    size: FloatArray
    yaw: FloatArray
    quat: FloatArray | None = None
    valid: NDArray[np.bool_] | None = None

    def boxes(self) -> list[Box | None]:
        """The slots as `Box` es (None where empty); needs ``quat`` and ``valid``."""
        if self.quat is None or self.valid is None:
            raise UsageError("these slot boxes carry no orientations")
        return [Box(f"slot_{k}", self.pos[k], self.size[k], self.quat[k]) if self.valid[k] else None
                for k in range(len(self.pos))]

    @staticmethod
    def from_boxes(boxes: Sequence[Box | None], n_max: int) -> SlotBoxes:
        """Slot k holds ``boxes[k]`` (None = empty); pads to ``n_max``."""
        if len(boxes) > n_max:
            raise UsageError(f"{len(boxes)} boxes do not fit into {n_max} slots")
        pos, size, yaw = np.zeros((n_max, 3)), np.zeros((n_max, 3)), np.zeros(n_max)
        quat, valid = np.tile([1.0, 0.0, 0.0, 0.0], (n_max, 1)), np.zeros(n_max, bool)
        for k, box in enumerate(boxes):
            if box is not None:
                pos[k], size[k], yaw[k], quat[k], valid[k] = box.pos, box.size, box.yaw, box.quat, True
        return SlotBoxes(pos, size, yaw, quat, valid)


class SlotPolicy(Protocol):
    """See the module docstring: the array form every policy here implements."""

    def __call__(
        self,
        obs: NDArray[np.floating],
        target: int,
        boxes: SlotBoxes,
        feasible: NDArray[np.bool_] | None,
        rng: np.random.Generator,
    ) -> int: ...


class RandomPolicy:
    """Uniformly random valid, feasible slot (seeded through ``rng``)."""

    def __call__(
        self,
        obs: NDArray[np.floating],
        target: int,
        boxes: SlotBoxes,
        feasible: NDArray[np.bool_] | None,
        rng: np.random.Generator,
    ) -> int:
        _, allowed = check_inputs(np.asarray(obs), target, boxes.pos, feasible)
        return int(rng.choice(np.flatnonzero(allowed)))


class ConservativePolicy:
    """argmax_i Q(s, e_i) over valid, feasible slots; ignores the target."""

    def __init__(self, critic: QCritic) -> None:
        self.critic = critic

    def __call__(
        self,
        obs: NDArray[np.floating],
        target: int,
        boxes: SlotBoxes,
        feasible: NDArray[np.bool_] | None,
        rng: np.random.Generator,
    ) -> int:
        _, allowed = check_inputs(np.asarray(obs), target, boxes.pos, feasible)
        dtype = next(self.critic.parameters()).dtype
        with torch.no_grad():
            q = self.critic.q_all(torch.as_tensor(np.asarray(obs), dtype=dtype)).numpy()
        return int(np.argmax(np.where(allowed, q, -np.inf)))


class ClutterNavPolicy:
    """The planner as a policy; ``last`` keeps the most recent `PlannerDecision` for logging."""

    def __init__(self, critic: QCritic, k: int = K_SAMPLES, lam: float = LAMBDA_PER_M) -> None:
        self.critic, self.k, self.lam = critic, k, lam
        self.last: PlannerDecision | None = None

    def __call__(
        self,
        obs: NDArray[np.floating],
        target: int,
        boxes: SlotBoxes,
        feasible: NDArray[np.bool_] | None,
        rng: np.random.Generator,
    ) -> int:
        self.last = plan(self.critic, obs, target, boxes.pos, feasible, rng, self.k, self.lam)
        return self.last.choice


class ExposurePolicy:
    """`policies.planner.plan_exposure` as a policy; ``last`` keeps the latest decision."""

    def __init__(self, critic: QCritic, weight: float = EXPOSURE_WEIGHT) -> None:
        self.critic, self.weight = critic, weight
        self.last: PlannerDecision | None = None

    def __call__(
        self,
        obs: NDArray[np.floating],
        target: int,
        boxes: SlotBoxes,
        feasible: NDArray[np.bool_] | None,
        rng: np.random.Generator,
    ) -> int:
        goal = None
        if getattr(self.critic, "goal_dim", 0):
            from twin.rl.goal import goal_features

            goal = goal_features(boxes.boxes(), int(target))
        self.last = plan_exposure(self.critic, obs, target, boxes.pos, feasible, self.weight, goal)
        return self.last.choice

    def hidden_target(self, obs: NDArray[np.floating], boxes: SlotBoxes, feasible: NDArray[np.bool_] | None,
                      rng: np.random.Generator) -> int:
        """The target is not seen (under the pile): dig from the top, the removable first,
        ``S_i = minmax(Q)_i + w · minmax(top_i)``."""
        from policies.planner import minmax

        obs = np.asarray(obs)
        valid = obs[:, -1] >= 0.5
        allowed = valid & (np.ones(len(valid), bool) if feasible is None else np.asarray(feasible, bool))
        if not allowed.any():
            raise UsageError("no valid object is feasible: nothing can be removed")
        dtype = next(self.critic.parameters()).dtype
        with torch.no_grad():
            q = self.critic.q_all(torch.as_tensor(obs, dtype=dtype)).numpy().astype(float)
        top = boxes.pos[:, 2] + boxes.size[:, 2] / 2
        idx = np.flatnonzero(valid)
        score = np.full(len(valid), -np.inf)
        score[idx] = minmax(q[idx]) + self.weight * minmax(top[idx])
        choice = int(np.argmax(np.where(allowed, score, -np.inf)))
        # the decision as logged: Q, the height term in the influence's place, S (NaN off the pile)
        nan = np.full(len(valid), np.nan)
        height = nan.copy()
        height[idx] = minmax(top[idx])
        self.last = PlannerDecision(np.where(valid, q, np.nan), height, np.where(valid, score, np.nan), choice, -1,
                                    np.zeros(0))
        return choice


def footprint(pos: FloatArray, size: FloatArray, yaw: float, margin: float) -> FloatArray:
    """Corners (4, 2) of the box's xy footprint, half extents inflated by ``margin`` (m)."""
    c, s = np.cos(yaw), np.sin(yaw)
    hx, hy = size[0] / 2 + margin, size[1] / 2 + margin
    local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    return pos[:2] + local @ np.array([[c, s], [-s, c]])


def rectangles_overlap(a: FloatArray, b: FloatArray) -> bool:
    """Separating-axis test for two convex quads (4, 2); touching edges do not overlap."""
    for quad in (a, b):
        for e in range(4):
            edge = quad[(e + 1) % 4] - quad[e]
            axis = np.array([-edge[1], edge[0]])
            pa, pb = a @ axis, b @ axis
            if pa.max() <= pb.min() or pb.max() <= pa.min():
                return False
    return True


class GeometricPolicy:
    """Top-down occlusion heuristic (see the module docstring).

    Args:
        margin: footprint inflation (m) for the fingers' clearance.
        tol: vertical tolerance (m) for "rests on".
    """

    def __init__(self, margin: float = 0.01, tol: float = 0.005) -> None:
        self.margin, self.tol = margin, tol

    def blockers(self, valid: NDArray[np.bool_], target: int, boxes: SlotBoxes) -> list[int]:
        """Valid slots that cover the target, directly or through other blockers."""
        idx = np.flatnonzero(valid)
        top = boxes.pos[:, 2] + boxes.size[:, 2] / 2
        quads = {int(i): footprint(boxes.pos[i], boxes.size[i], boxes.yaw[i], self.margin) for i in idx}

        def covers(j: int, i: int) -> bool:
            above = boxes.pos[j, 2] > top[i] - self.tol
            return bool(above) and rectangles_overlap(quads[j], quads[i])

        found: list[int] = []
        frontier = [target]
        while frontier:
            i = frontier.pop()
            for j in idx:
                if j != target and j not in found and covers(int(j), i):
                    found.append(int(j))
                    frontier.append(int(j))
        return found

    def __call__(
        self,
        obs: NDArray[np.floating],
        target: int,
        boxes: SlotBoxes,
        feasible: NDArray[np.bool_] | None,
        rng: np.random.Generator,
    ) -> int:
        valid, allowed = check_inputs(np.asarray(obs), target, boxes.pos, feasible)
        top = boxes.pos[:, 2] + boxes.size[:, 2] / 2
        for j in sorted(self.blockers(valid, int(target), boxes), key=lambda j: (-top[j], j)):
            if allowed[j]:
                return j
        if allowed[int(target)]:
            return int(target)
        return int(np.argmax(np.where(allowed, top, -np.inf)))

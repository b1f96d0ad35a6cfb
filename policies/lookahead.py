"""Multi-step twin lookahead: search removal orders on physics snapshots (a reference, slow, truth).

What the physics allows, as a yardstick for every policy in the tables. At each decision, on the
twin's own true state (a reference, not a robot-side policy: it reads ground truth in every
mode):

* the target graspable → take it;
* else a depth-first search over removal sequences of length ≤ ``depth``: at each node the
  graspable objects (`twin.rl.offer.Feasibility` on the true boxes) are tried in the order of
  their distance to the target (the ``width`` nearest), each by a label removal
  (`twin.skill.label_removal`) from the node's snapshot, until ``budget`` label removals are
  spent. A sequence ends where the target becomes graspable or is out.
* Value of a sequence ``a_1 … a_m``: lexicographic — fewest removals to a graspable target
  (``m`` if reached, else ``depth + occlusion`` at its leaf, `twin.rl.labels.occlusion`), then the
  largest summed reward (−O_d − 0.1·D_total − penalty per failure). The choice is ``a_1`` of the
  best sequence; no sequence (nothing graspable) → the nearest feasible object.

The executed removal is the episode's own full removal; only the search uses label removals.
Deterministic: candidates are ordered by distance, ties by slot.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from twin import truth
from twin.errors import UsageError
from twin.rl.env import RemovalEnv
from twin.rl.labels import target_status
from twin.rl.observe import Observation
from twin.rl.offer import Feasibility, neighbours
from twin.skill.label_removal import label_removal, place_arm


@dataclass(frozen=True)
class LookaheadParams:
    depth: int = 2  # removals per searched sequence
    width: int = 4  # candidates tried per node (nearest to the target)
    budget: int = 24  # label removals per decision

    def __post_init__(self) -> None:
        if self.depth < 1 or self.width < 1 or self.budget < 1:
            raise UsageError(f"lookahead depth, width and budget must be >= 1, got {self.depth}, {self.width}, "
                             f"{self.budget}")


class LookaheadPolicy:
    """`twin.rl.episode.Policy` searching on the env's twin (see the module docstring)."""

    def __init__(self, env: RemovalEnv, params: LookaheadParams | None = None) -> None:
        if env.mode != "physical":
            raise UsageError("the lookahead reference searches physical removals: use --mode physical")
        self.env, self.p = env, params or LookaheadParams()
        self.last: dict[str, Any] = {}

    def _order(self, obs: Observation, mask: np.ndarray) -> list[int]:
        t = obs.target_slot
        tp = obs.boxes[t].pos if t is not None and obs.boxes[t] is not None else np.zeros(3)  # type: ignore[union-attr]
        slots = [int(i) for i in np.flatnonzero(mask)]
        return sorted(slots, key=lambda i: (float(np.linalg.norm(obs.boxes[i].pos - tp)), i))  # type: ignore[union-attr]

    def __call__(self, obs: Observation, feasible: np.ndarray, rng: np.random.Generator) -> int:
        with truth.scoring():  # a reference on the twin's own true state, not the robot side (`twin.truth`)
            return self._choose(obs, feasible)

    def _choose(self, obs: Observation, feasible: np.ndarray) -> int:
        env = self.env
        assert env.scenario is not None and env.rig is not None
        if obs.target_slot is not None and feasible[obs.target_slot]:
            self.last = {"reason": "target graspable", "tried": 0}
            return int(obs.target_slot)
        judge = Feasibility(env.skill.grasp if env.skill else None)
        root = env.snapshot()
        q_home = env.rig.arm.actual_q()
        spent = [0]
        best: list[tuple[tuple[float, float], int]] = []

        def search(node_obs: Observation, allowed: np.ndarray, depth: int, first: int | None, reward: float) -> None:
            snap = env.snapshot()
            for slot in self._order(node_obs, allowed)[: self.p.width]:
                if spent[0] >= self.p.budget:
                    return
                env.restore(snap)
                name = node_obs.names[slot]
                assert name is not None
                ranked = judge.ranked(node_obs.boxes[slot], neighbours(node_obs.boxes, slot))  # type: ignore[arg-type]
                out = label_removal(env.scenario.scene, env.rig.arm, env.rig.gripper, name,  # type: ignore[union-attr]
                                    env.skill, env.moved_threshold, candidates=ranked)
                spent[0] += 1
                r = reward + out.reward - (0.0 if out.success else env.failure_penalty)
                a1 = slot if first is None else first
                grasp_ok, occ, _ = target_status(env.scenario.scene, env.scenario.target, judge)  # type: ignore[union-attr]
                steps = self.p.depth - depth + 1
                if grasp_ok:
                    best.append(((steps, -r), a1))
                    continue
                best.append(((self.p.depth + occ, -r), a1))
                if depth > 1:
                    place_arm(env.scenario.scene, env.rig.arm, q_home)  # type: ignore[union-attr]
                    nxt = env.observe()
                    search(nxt, judge.graspable(nxt) & nxt.valid, depth - 1, a1, r)
            env.restore(snap)

        try:
            search(obs, feasible & obs.valid, self.p.depth, None, 0.0)
        finally:
            env.restore(root)
            env.last = obs
        self.last = {"tried": spent[0], "sequences": len(best)}
        if not best:
            return self._order(obs, feasible)[0]
        value, choice = min(best, key=lambda b: (b[0], b[1]))
        self.last["value"] = [float(v) for v in value]
        return choice

"""One-step lookahead oracle: try each candidate on a snapshot of the physics, keep the cheapest
that reduces the target's occlusion (an upper reference, slow by design).

Occlusion of the target = the number of objects that cover it (`twin.skill.grasp.covering`: above it,
overlapping its footprint) plus one when the removal skill cannot grasp it. If the target is
graspable it is taken at once. Otherwise every feasible candidate (in physical mode at most
``max_candidates``, the nearest to the target) is removed on a snapshot in the env's own mode, its
reward and the occlusion after it recorded, and the state restored. The choice: the best reward
among candidates that lower the occlusion, else the best reward overall.

The oracle is a reference, not a robot-side policy: it plays candidates on the simulator itself,
so its reads of the truth are marked as such (`twin.truth.scoring`) and it runs in perception
mode too (it then knows more than any robot could).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from twin import truth
from twin.geometry.box import Box
from twin.rl.env import RemovalEnv
from twin.rl.observe import Observation
from twin.skill.grasp import covering
from twin.skill.grasp_rank import plan_grasp


def occlusion(target: Box, others: list[Box]) -> int:
    near = [b for b in others if float(np.linalg.norm(b.pos[:2] - target.pos[:2])) < 0.25]
    return len(covering(target, near)) + (0 if plan_grasp(target, near)[0] is not None else 1)


class OraclePolicy:
    def __init__(self, env: RemovalEnv, max_candidates: int = 6) -> None:
        self.env, self.max_candidates = env, max_candidates
        self.last: dict[str, Any] = {}

    def _occlusion_now(self) -> int:
        sc = self.env.scenario
        assert sc is not None
        scene = sc.scene
        if sc.target in scene.removed:
            return 0
        t = scene.true_boxes([sc.target])[0]
        return occlusion(t, scene.true_boxes([n for n in scene.present if n != sc.target]))

    def __call__(self, obs: Observation, feasible: np.ndarray, rng: np.random.Generator) -> int:
        with truth.scoring():  # the simulator itself (see the module docstring)
            return self._choose(obs, feasible)

    def _choose(self, obs: Observation, feasible: np.ndarray) -> int:
        env = self.env
        assert env.scenario is not None
        if obs.target_slot is not None and feasible[obs.target_slot]:
            self.last = {"reason": "target graspable"}
            return obs.target_slot
        cands = [int(i) for i in np.flatnonzero(feasible)]
        if env.mode == "physical" and obs.target_slot is not None and obs.boxes[obs.target_slot] is not None:
            tp = obs.boxes[obs.target_slot].pos  # type: ignore[union-attr]
            cands.sort(key=lambda i: float(np.linalg.norm(obs.boxes[i].pos - tp)))  # type: ignore[union-attr]
            cands = cands[: self.max_candidates]
        before = self._occlusion_now()
        tried: list[tuple[int, float, int]] = []
        for slot in cands:
            snap = env.snapshot()
            out = env.remove_slot(slot)
            reward = out.reward - (0.0 if out.success else env.failure_penalty)
            tried.append((slot, reward, self._occlusion_now()))
            env.restore(snap)
        reducing = [t for t in tried if t[2] < before]
        pool = reducing or tried
        best = max(pool, key=lambda t: (t[1], -t[0]))
        self.last = {"occlusion": before, "tried": len(tried), "reducing": len(reducing)}
        return best[0]

"""Predict before acting: try the best grasp candidates on a twin, then execute the best one.

A `TwinPredictor` is the removal skill's ``predictor`` (`twin.skill.skill.remove_object`). Given the
ranked feasible candidates it takes a snapshot of a twin (`twin.skill.rig.Rig`: physics state and the
drivers' command state), and for each of the first ``candidates`` (within ``max_wall_s`` of
wall time) runs the removal with that candidate alone on the twin, lets the pile settle for
``settle_s`` and measures the disturbance D (m) and the objects moved, then restores the
snapshot. The candidates come back ordered by the prediction: predicted successes by D, then
the untried ones in their ranked order, then predicted failures. The wall-time budget is off by
default: it makes the result depend on the machine's speed (same seed, different outcome); the
candidate budget does not.

Which twin:

* ``snapshot`` — the very physics the removal then runs in (the in-process twin). MuJoCo's
  sleep countdown is not part of its state vector, so the snapshot is restored once *before*
  the first rollout too: every rollout and the real removal start from the same state, and the
  prediction of the executed candidate is exact;
* ``shadow`` — a twin built from the boxes the robot knows (`twin.skill.rig.shadow_rig`: perception or ground
  truth, with the arm at its measured joints), what the hardware bridge has: a prediction from
  estimates, whose match with what then happens is worth measuring.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from twin.errors import UsageError
from twin.geometry.box import Box
from twin.skill.grasp import Grasp

MODES = ("snapshot", "shadow")


@dataclass(frozen=True)
class PredictParams:
    candidates: int = 3  # best candidates tried per removal
    max_wall_s: float | None = None  # wall-time budget of one removal's rollouts (breaks same-seed-same-result)
    settle_s: float = 3.0  # s of sim time (at most) the pile settles before D is measured, as a removal
    mode: str = "snapshot"

    def __post_init__(self) -> None:
        if not isinstance(self.candidates, int) or self.candidates < 1:
            raise UsageError(f"prediction candidate budget must be an integer >= 1, got {self.candidates!r}")
        if self.max_wall_s is not None and not (np.isfinite(self.max_wall_s) and self.max_wall_s > 0):
            raise UsageError(f"prediction wall-time budget must be > 0 s, got {self.max_wall_s!r}")
        if self.mode not in MODES:
            raise UsageError(f"unknown prediction mode {self.mode!r}; allowed: {', '.join(MODES)}")


class TwinPredictor:
    """The skill's ``predictor`` on ``rig`` for removing object ``name`` (see the module)."""

    def __init__(self, rig: Any, name: str, box: Box, others: list[Box], skill_params: Any,
                 params: PredictParams | None = None, moved_threshold: float = 0.01,
                 rebuild: Callable[[list[Box], np.ndarray], Any] | None = None) -> None:
        # rebuild(boxes, q) -> a fresh shadow twin (`twin.skill.rig.shadow_rig`), used in ``shadow``
        # mode after a push moved the estimates; None keeps the twin it was given.
        self.rig, self.name, self.box, self.others = rig, name, box, others
        self.rebuild = rebuild
        self.skill, self.params, self.moved_threshold = skill_params, params or PredictParams(), moved_threshold
        self.tried: list[dict[str, Any]] = []

    def rollout(self, g: Grasp) -> dict[str, Any]:
        from twin.skill.removal import remove_physical

        p = replace(self.skill, max_attempts=1, push=None)
        out, _ = remove_physical(self.rig.scene, self.rig.arm, self.rig.gripper, self.name, self.box,
                                 self.others, p, self.moved_threshold, settle_s=self.params.settle_s,
                                 candidates=[g])
        return {"success": out.success, "outcome": out.outcome, "disturbance_m": out.disturbance_m,
                "moved": out.moved, "pose": g.pose()}

    def __call__(self, feasible: list[Grasp], box: Box | None = None,
                 others: list[Box] | None = None) -> tuple[list[Grasp], dict[str, Any]]:
        """Order ``feasible``; ``box``/``others``: the estimates now (after a push, the fresh ones;
        a shadow twin is then rebuilt from them)."""
        if box is not None and others is not None:
            moved = not np.allclose(box.pos, self.box.pos) or len(others) != len(self.others)
            if self.params.mode == "shadow" and moved and self.rebuild is not None:
                self.rig, self.name = self.rebuild([box, *others], self.rig.arm.actual_q()), box.name
            self.box, self.others = box, others
        t0 = time.perf_counter()
        scene, rig = self.rig.scene, self.rig
        snap, ctrl = scene.snapshot(), rig.snapshot()
        n_exec = len(rig.arm.executed)
        results: list[tuple[int, dict[str, Any]]] = []
        for rank, g in enumerate(feasible[: self.params.candidates]):
            budget = self.params.max_wall_s
            if results and budget is not None and time.perf_counter() - t0 > budget:
                break
            scene.restore(snap)
            rig.restore(ctrl)
            results.append((rank, self.rollout(g)))
        scene.restore(snap)
        rig.restore(ctrl)
        del rig.arm.executed[n_exec:]
        tried = {r for r, _ in results}
        ok = sorted((r for r in results if r[1]["success"]), key=lambda r: (r[1]["disturbance_m"], r[0]))
        bad = [r for r in results if not r[1]["success"]]
        order = [r for r, _ in ok] + [k for k in range(len(feasible)) if k not in tried] + [r for r, _ in bad]
        self.tried = [{"rank": r, **res} for r, res in results]
        best = dict(results[[r for r, _ in results].index(order[0])][1]) if order[0] in tried else None
        info = {"mode": self.params.mode, "tried": self.tried, "chosen_rank": order[0], "predicted": best,
                "wall_s": time.perf_counter() - t0}
        return [feasible[k] for k in order], info

"""Dense labels from the twin: every graspable object of a visited state, removed from a snapshot.

SAC sees one noisy outcome per visited state; the twin can measure all of them. For one task
(`LabelTask`: a scenario, a scene seed, a behaviour policy and a depth ``k``) the generator

1. builds the scene (physical mode, ground truth: labels are the twin's measurements),
2. at each visited state ``s_t`` (t = 0 .. k−1): records every slot's true box, the observation
   of every feature set (`twin.rl.features.FEATURE_SETS`), the graspable mask
   (`twin.rl.offer.Feasibility`) and the target's status; then for every graspable object ``i``
   restores the snapshot of ``s_t``, label-removes ``i`` (`twin.skill.label_removal`) and records
   its outcome — success, failure reason, ``O_d``, ``D_total``, objects moved beyond 5 cm — and
   the target's status after it (`target_status`: graspable, occlusion, exposed share of its top),
3. lets the behaviour policy choose one of the graspable objects and continues from that
   label's own end state (the arm put back at its start pose, the pinch opened): the states a
   pile passes through under that policy. The task ends after ``k`` states, when the target
   was taken, or when nothing is graspable.

Occlusion of the target (`occlusion`): the objects covering it (`twin.skill.grasp.covering`)
plus one when the skill cannot grasp it; 0 once it is out. The label ``progress_i =
occlusion(s) − occlusion(s after removing i)`` says how much removing ``i`` uncovered it.

Per state the arrays of `STATE_FIELDS`, per slot those of `SLOT_FIELDS` (stacked over the task's
states by `label_task`). Everything is seeded: the scene by its seed, the behaviour by
``[task.trial, task.scenario_seed]``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from twin.geometry.box import Box
from twin.rl.env import RemovalEnv
from twin.rl.features import FEATURE_SETS, state_from_boxes
from twin.rl.observe import Observation
from twin.rl.offer import Feasibility, neighbours
from twin.sim.physics import TABLE_TOP_Z
from twin.sim.scene import Scene
from twin.skill.grasp import covering
from twin.skill.label_removal import label_removal, place_arm
from twin.skill.skill import SkillParams, tcp_yaw

LABEL_VERSION = 1
REASONS = ("success", "infeasible", "unreachable", "descent_blocked", "grasp_missed", "dropped", "collision",
           "push_failed", "other")
NEAR_TARGET = 0.25  # m, horizontal radius of the objects that count for the target's occlusion
STATE_FIELDS = ("step", "target_slot", "target_graspable", "target_occlusion", "target_exposed", "chosen")
SLOT_FIELDS = ("pos", "quat", "size", "valid", "graspable", "labelled", "success", "reason", "moved",
               "disturbance", "moved_far", "target_graspable_after", "target_occlusion_after",
               "target_exposed_after", "sim_time", "wall_time")


@dataclass(frozen=True)
class LabelTask:
    """One labelled episode: ``policy`` is the behaviour, ``trial`` the scene index."""

    scenario: str
    policy: str
    trial: int
    scenario_seed: int
    depth: int

    @property
    def key(self) -> str:
        return f"{self.scenario}-{self.scenario_seed}-{self.policy}"


def occlusion(target: Box, others: list[Box], graspable: bool) -> int:
    """Objects covering ``target`` plus one when it cannot be grasped (see the module docstring)."""
    near = [b for b in others if float(np.linalg.norm(b.pos[:2] - target.pos[:2])) < NEAR_TARGET]
    return len(covering(target, near)) + (0 if graspable else 1)


def target_status(scene: Scene, target: str, judge: Feasibility) -> tuple[bool, int, float]:
    """(graspable, occlusion, exposed share of its top) of ``target`` on the scene's true boxes;
    ``(True, 0, 1.0)`` once it is out of the cell."""
    from twin.rl.support import support_features

    if target in scene.removed:
        return True, 0, 1.0
    boxes = scene.true_boxes()
    k = next(i for i, b in enumerate(boxes) if b.name == target)
    me, others = boxes[k], boxes[:k] + boxes[k + 1:]
    near = [b for b in others if float(np.linalg.norm(b.pos[:2] - me.pos[:2])) < NEAR_TARGET]
    covered = covering(me, near)
    graspable = not covered and judge.grasp_verdict(me, near)
    exposed = 1.0 - float(support_features([me, *near])[0, 2])
    return graspable, len(covered) + (0 if graspable else 1), exposed


def _reason_code(reason: str) -> int:
    return REASONS.index(reason) if reason in REASONS else REASONS.index("other")


def _empty_slots(n_max: int) -> dict[str, np.ndarray]:
    return {"pos": np.zeros((n_max, 3), np.float32), "quat": np.zeros((n_max, 4), np.float32),
            "size": np.zeros((n_max, 3), np.float32), "valid": np.zeros(n_max, bool),
            "graspable": np.zeros(n_max, bool), "labelled": np.zeros(n_max, bool),
            "success": np.zeros(n_max, bool), "reason": np.zeros(n_max, np.int8),
            "moved": np.zeros(n_max, np.int16), "disturbance": np.zeros(n_max, np.float32),
            "moved_far": np.zeros(n_max, np.int16), "target_graspable_after": np.zeros(n_max, bool),
            "target_occlusion_after": np.zeros(n_max, np.int16),
            "target_exposed_after": np.zeros(n_max, np.float32),
            "sim_time": np.zeros(n_max, np.float32), "wall_time": np.zeros(n_max, np.float32)}


Choose = Callable[[Observation, np.ndarray, np.random.Generator], int]


class Labeller:
    """Labels the states of `LabelTask` episodes on one `RemovalEnv` (physical, truth)."""

    def __init__(self, env: RemovalEnv, params: SkillParams | None = None) -> None:
        if env.mode != "physical" or env.source != "truth":
            raise ValueError("labels are measured on the twin: a physical, ground-truth RemovalEnv is needed")
        self.env, self.params = env, params or SkillParams()
        self.judge = Feasibility(self.params.grasp)  # verdicts and rankings cached over a task's states

    def label_state(self) -> tuple[dict[str, Any], dict[int, Any]]:
        """Label the env's current state; returns (per-slot and per-state records, the end
        snapshot of every labelled slot). The env is left as it was (restored)."""
        env, p = self.env, self.params
        assert env.scenario is not None and env.last is not None and env.rig is not None
        scene, target, obs = env.scenario.scene, env.scenario.target, env.last
        judge = self.judge
        rec: dict[str, Any] = _empty_slots(env.n_max)
        for k, b in enumerate(obs.boxes):
            if b is not None:
                rec["pos"][k], rec["quat"][k], rec["size"][k] = b.pos, b.quat, b.size
        rec["valid"] = obs.valid.copy()
        rec["graspable"] = judge.graspable(obs) & obs.valid
        for name in FEATURE_SETS:
            rec[f"obs_{name}"] = state_from_boxes(obs.boxes, TABLE_TOP_Z, name)
        tg, tocc, texp = target_status(scene, target, judge)
        rec.update(target_slot=-1 if obs.target_slot is None else int(obs.target_slot), target_graspable=tg,
                   target_occlusion=tocc, target_exposed=texp)
        snap = env.snapshot()
        ends: dict[int, Any] = {}
        for slot in np.flatnonzero(rec["graspable"]):
            label_name = obs.names[slot]
            assert label_name is not None
            env.restore(snap)
            t0 = time.perf_counter()
            ranked = judge.ranked(obs.boxes[slot], neighbours(obs.boxes, int(slot)))  # type: ignore[arg-type]
            out = label_removal(scene, env.rig.arm, env.rig.gripper, label_name, p, env.moved_threshold,
                                candidates=ranked)
            after = target_status(scene, target, judge)
            rec["labelled"][slot] = True
            rec["success"][slot], rec["reason"][slot] = out.success, _reason_code(out.outcome)
            rec["moved"][slot], rec["disturbance"][slot], rec["moved_far"][slot] = (
                out.moved, out.disturbance_m, out.moved_far)
            rec["target_graspable_after"][slot], rec["target_occlusion_after"][slot] = after[0], after[1]
            rec["target_exposed_after"][slot] = after[2]
            rec["sim_time"][slot], rec["wall_time"][slot] = out.sim_time_s, time.perf_counter() - t0
            ends[int(slot)] = env.snapshot()
        env.restore(snap)
        return rec, ends

    def label_task(self, task: LabelTask, choose: Choose, on_state: Callable[[int], None] | None = None
                   ) -> dict[str, np.ndarray]:
        """All states of one task, stacked: per-slot fields (S, n_max, ...), per-state fields (S,)."""
        env = self.env
        env.reset(seed=task.trial, options={"scenario": task.scenario, "scenario_seed": task.scenario_seed})
        assert env.rig is not None and env.scenario is not None
        q_home = env.rig.arm.actual_q()
        self.judge = Feasibility(self.params.grasp, ref_yaw=tcp_yaw(env.rig.arm.actual_tcp_pose()))
        rng = np.random.default_rng([task.trial, task.scenario_seed])
        states: list[dict[str, Any]] = []
        for step in range(task.depth):
            rec, ends = self.label_state()
            rec["step"] = step
            labelled = rec["labelled"]
            chosen = int(choose(env.last, labelled.copy(), rng)) if labelled.any() else -1  # type: ignore[arg-type]
            if chosen >= 0 and not labelled[chosen]:
                raise ValueError(f"behaviour {task.policy!r} chose slot {chosen}, which is not graspable")
            rec["chosen"] = chosen
            states.append(rec)
            if on_state is not None:
                on_state(int(labelled.sum()))
            if chosen < 0 or (chosen == rec["target_slot"] and rec["success"][chosen]):
                break
            env.restore(ends[chosen])
            place_arm(env.scenario.scene, env.rig.arm, q_home)
            env.rig.gripper.move(self.params.open_position, 255, self.params.close_force, wait=True)
            env.observe()
            if not env.last.valid.any():  # type: ignore[union-attr]
                break
        return stack(states)


def stack(states: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """Stack per-state records into arrays with a leading state axis."""
    if not states:
        return {}
    return {k: np.stack([np.asarray(s[k]) for s in states]) for k in states[0]}

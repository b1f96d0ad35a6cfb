"""Remove one object and measure what the rest of the pile did — one function for every world.

Two modes share one outcome record:

* ``physical`` — the arm and gripper run the removal skill (`twin.skill.skill.remove_object`), and
  the world it happens in (a `twin.skill.cell.Cell`: the twin's scene, the emulated cell, a real
  cell seen by a camera) confirms and scores it: `remove_on`;
* ``delete`` — the paper's mode, twin only: the object is deleted from the scene (`remove_delete`).

Then the remaining objects settle again and the disturbance is measured on the cell's scoring
positions ``c`` (the twin's truth; perceived centroids on a real cell):
``D_total = Σ_i ‖c_i^post − c_i^pre‖`` over the other objects (m) — an object that vanished
without being taken counts as moved by ``gone_m`` — and ``O_d`` = the number of them displaced by
more than ``moved_threshold`` (default 1 cm). The reward of the critic is
``-O_d - 0.1·D_total`` (paper, Sec. II.D).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from twin import truth
from twin.errors import UsageError
from twin.geometry.box import Box
from twin.sim.scene import Scene
from twin.skill.cell import BIN_WAIT_S, KEEP_AWAKE_S, TRUTH_MEASURED, Cell, SceneCell, settle_until
from twin.skill.grasp import Grasp
from twin.skill.skill import Predictor, Reobserve, SkillParams, SkillResult, remove_object

__all__ = ["BIN_WAIT_S", "FAR_THRESHOLD", "KEEP_AWAKE_S", "MODES", "RemovalOutcome", "check_unnamed", "measure",
           "remove_delete", "remove_on", "remove_physical", "settle_until"]

MODES = ("physical", "delete")
REWARD_DISTURBANCE_WEIGHT = 0.1
FAR_THRESHOLD = 0.05  # m; the paper's hardware table counts objects moved beyond 5 cm


@dataclass
class RemovalOutcome:
    object: str
    mode: str
    success: bool
    outcome: str  # "success" or the failure reason
    disturbance_m: float
    moved: int
    moved_names: list[str] = field(default_factory=list)
    settled: bool = True
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    message: str = ""
    measured: str = TRUTH_MEASURED
    moved_far: int = 0  # objects displaced by more than FAR_THRESHOLD (5 cm)
    attempts: int = 0  # grasp candidates the skill tried (physical)
    pushed: bool = False  # the skill pushed something first
    prediction: dict[str, Any] | None = None  # what predict-before-act said, and whether it matched
    extra: dict[str, Any] = field(default_factory=dict)  # what the cell adds (merged into the JSON record)

    @property
    def reward(self) -> float:
        return -float(self.moved) - REWARD_DISTURBANCE_WEIGHT * self.disturbance_m

    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        out.update(out.pop("extra"))
        out["reward"] = self.reward
        return out

    def record_skill(self, skill: SkillResult) -> None:
        """What the skill did, in the outcome: candidates tried, a push, the prediction and
        whether it matched what happened (the one place this is recorded)."""
        self.attempts, self.pushed = len(skill.attempts), skill.push is not None
        if skill.prediction is None:
            return
        pred = dict(skill.prediction)
        pred.pop("wall_s", None)  # outcome records stay deterministic; the wall time is in the SkillResult
        guess = pred.get("predicted") or {}
        pred["match"] = bool(guess) and guess.get("success") == self.success
        pred["disturbance_error_m"] = (abs(guess["disturbance_m"] - self.disturbance_m)
                                       if guess and self.success and guess.get("success") else None)
        self.prediction = pred


def measure(before: dict[str, np.ndarray], after: dict[str, np.ndarray], threshold: float,
            taken: Iterable[str] = (), gone_m: float = 0.05) -> tuple[float, list[str], int]:
    """Sum of centroid displacements ‖after − before‖ (m) of the objects in ``before`` that were
    not ``taken``, the names of those displaced by more than ``threshold``, and how many moved
    more than `FAR_THRESHOLD`. An object missing from ``after`` (vanished, not taken) counts as
    moved by ``gone_m``."""
    total, moved, far = 0.0, [], 0
    out = set(taken)
    for name, p0 in before.items():
        if name in out:
            continue
        d = float(np.linalg.norm(after[name] - p0)) if name in after else gone_m
        total += d
        if d > threshold:
            moved.append(name)
        far += d > FAR_THRESHOLD
    return total, moved, far


def remove_delete(scene: Scene, name: str, moved_threshold: float = 0.01, settle_s: float = 3.0) -> RemovalOutcome:
    """The paper's removal: delete ``name``, let the pile settle, measure on ground truth (a
    simulator-side operation: every read here is scoring)."""
    scene.check_object(name)
    cell = SceneCell(scene)
    t_wall, t_sim = time.perf_counter(), scene.time
    before = cell.positions(gone=name)
    with truth.scoring():
        scene.delete(name)
        settled, _ = scene.settle(max_time=settle_s, keep_awake_s=KEEP_AWAKE_S)
    total, moved, far = measure(before, cell.positions(), moved_threshold)
    return RemovalOutcome(name, "delete", True, "success", total, len(moved), moved, settled,
                          scene.time - t_sim, time.perf_counter() - t_wall, moved_far=far)


def check_unnamed(name: str | None, box: Box | None, score_landed: bool) -> None:
    """A physical removal without the true object's name needs the perceived ``box`` and
    ``score_landed`` (the twin then scores what lands in the bin), or `UsageError`."""
    if name is None and (box is None or not score_landed):
        raise UsageError("a removal without the true object's name needs the perceived box and score_landed")


def remove_on(cell: Cell, arm: Any, gripper: Any, name: str | None, box: Box, others: list[Box],
              params: SkillParams | None = None, moved_threshold: float = 0.01, settle_s: float = 3.0,
              cloud: Any = None, predictor: Predictor | None = None, reobserve: Reobserve | None = None,
              candidates: list[Grasp] | None = None, on_phase: Callable[[str], None] | None = None,
              after_skill: Callable[[SkillResult], None] | None = None,
              gone_m: float = 0.05) -> tuple[RemovalOutcome, SkillResult]:
    """One physical removal of ``box`` on ``arm``/``gripper`` in ``cell``, scored by the cell.

    :param name: the cell's name of the object (its scoring name; None: a detection the twin links
        to no true object), left out of the disturbance.
    :param box: the estimate the skill plans with; ``others``: the other boxes the policy saw;
        ``cloud``, ``predictor``, ``reobserve``, ``candidates`` and ``on_phase`` are passed on to
        `twin.skill.skill.remove_object`.
    :param after_skill: called with the skill's result before the cell settles (fault checks of
        a real arm, the prediction twin's own bookkeeping).
    :param gone_m: m; what an object that vanished without being taken counts as moved.

    The arm ignores the object it picks and plans around ``[box, *others]`` (its
    ``obstacle_boxes``), except on a twin in truth mode (``cell.plans_on_truth``: the live poses)."""
    t_wall, t_sim = time.perf_counter(), cell.time()
    before = cell.positions(gone=name)
    ignored = set(arm.ignore)
    arm.ignore = ignored | {box.name} | ({name} if name is not None else set())
    arm.obstacle_boxes = None if cell.plans_on_truth else [box, *others]
    try:
        res = remove_object(arm, gripper, box, others, params, track=cell.lift_track(name), on_phase=on_phase,
                            cloud=cloud, predictor=predictor, reobserve=reobserve, candidates=candidates)
    finally:
        arm.ignore = ignored  # as it was (a prediction runs inside the removal it predicts)
    if after_skill is not None:
        after_skill(res)
    settled = cell.wait_settled(name, res.success, settle_s, before)
    after = cell.positions(gone=name if res.success else None)
    conf = cell.confirm_removal(name, box, res.success, before, after)
    if res.success and not conf.success:
        res.success, res.reason, res.message = False, conf.reason, conf.message
    total, moved, far = measure(before, after, moved_threshold, conf.taken, gone_m)
    label = conf.taken[0] if conf.taken else (name if name is not None else box.name)  # what was taken
    outcome = RemovalOutcome(label, "physical", res.success, "success" if res.success else res.reason, total,
                             len(moved), moved, settled, cell.time() - t_sim, time.perf_counter() - t_wall,
                             res.message, cell.measured, moved_far=far, extra=dict(conf.extra))
    outcome.record_skill(res)
    return outcome, res


def remove_physical(scene: Scene, arm: Any, gripper: Any, name: str | None, box: Box | None = None,
                    others: list[Box] | None = None, params: SkillParams | None = None,
                    moved_threshold: float = 0.01, settle_s: float = 3.0, cloud: Any = None,
                    predictor: Predictor | None = None, reobserve: Reobserve | None = None,
                    candidates: list[Grasp] | None = None, truth_track: bool = True,
                    score_landed: bool = False) -> tuple[RemovalOutcome, SkillResult]:
    """`remove_on` in the twin's scene (`twin.skill.cell.SceneCell`). ``box``/``others`` are the
    estimates the skill plans with (ground truth when omitted). ``truth_track``: the skill may
    check a lift on the object's true height (source "truth"); False (perception) leaves it the
    gripper status only. ``score_landed`` (perception): the objects that landed in the bin are the
    removed ones; ``name`` is then the true object the detection was linked to for scoring, or None
    when it matched none (a ghost, two boxes seen as one)."""
    check_unnamed(name, box, score_landed)
    if name is not None:
        scene.check_object(name)
    box = box if box is not None else scene.true_boxes([name])[0]  # type: ignore[list-item]
    others = others if others is not None else scene.true_boxes([n for n in scene.present if n != name])
    return remove_on(SceneCell(scene, truth_track, score_landed), arm, gripper, name, box, others, params,
                     moved_threshold, settle_s, cloud, predictor, reobserve, candidates)

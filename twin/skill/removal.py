"""Remove one object from a twin scene and measure what the rest of the pile did.

Two modes share one outcome record:

* ``physical`` — the UR5e and 3F run the removal skill (`twin.skill.skill.remove_object`); once the
  object lies in the bin it is taken out of the cell (so the bin never overflows);
* ``delete`` — the paper's mode: the object is deleted from the scene.

Then the remaining objects settle again and the disturbance is measured on ground truth:
``D_total = Σ_i ‖c_i^post − c_i^pre‖`` over the other objects (m) and ``O_d`` = the number of them
displaced by more than ``moved_threshold`` (default 1 cm). The reward of the critic is
``-O_d - 0.1·D_total`` (paper, Sec. II.D).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from twin.errors import UsageError
from twin.geometry.box import Box
from twin.sim.scene import Scene
from twin.skill.grasp import Grasp
from twin.skill.skill import Predictor, Reobserve, SkillParams, SkillResult, remove_object

MODES = ("physical", "delete")
REWARD_DISTURBANCE_WEIGHT = 0.1
FAR_THRESHOLD = 0.05  # m; the paper's hardware table counts objects moved beyond 5 cm
BIN_WAIT_S = 1.5  # s to wait for a released object to come to rest in the bin
KEEP_AWAKE_S = 0.3  # s after a removal during which objects are kept from sleeping (see Scene.settle)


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
    measured: str = "ground-truth centroids of the other objects before the removal and after they settle again"
    moved_far: int = 0  # objects displaced by more than FAR_THRESHOLD (5 cm)
    attempts: int = 0  # grasp candidates the skill tried (physical)
    pushed: bool = False  # the skill pushed something first
    prediction: dict[str, Any] | None = None  # what predict-before-act said, and whether it matched

    @property
    def reward(self) -> float:
        return -float(self.moved) - REWARD_DISTURBANCE_WEIGHT * self.disturbance_m

    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        out["reward"] = self.reward
        return out


def settle_until(scene: Scene, done: Callable[[], bool], max_s: float, chunk: int = 25) -> None:
    t_end = scene.time + max_s
    while scene.time < t_end and not done():
        scene.step(chunk)


def measure(scene: Scene, before: dict[str, np.ndarray], threshold: float) -> tuple[float, list[str], int]:
    """Sum of centroid displacements of the objects in ``before`` (still present), the names of
    those displaced by more than ``threshold``, and how many moved more than `FAR_THRESHOLD`."""
    total, moved, far = 0.0, [], 0
    for name, p0 in before.items():
        if name in scene.removed:
            continue
        d = float(np.linalg.norm(scene.pos(name) - p0))
        total += d
        if d > threshold:
            moved.append(name)
        far += d > FAR_THRESHOLD
    return total, moved, far


def remove_delete(scene: Scene, name: str, moved_threshold: float = 0.01, settle_s: float = 3.0) -> RemovalOutcome:
    scene.check_object(name)
    t_wall, t_sim = time.perf_counter(), scene.time
    before = {n: scene.pos(n) for n in scene.present if n != name}
    scene.delete(name)
    settled, _ = scene.settle(max_time=settle_s, keep_awake_s=KEEP_AWAKE_S)
    total, moved, far = measure(scene, before, moved_threshold)
    return RemovalOutcome(name, "delete", True, "success", total, len(moved), moved, settled,
                          scene.time - t_sim, time.perf_counter() - t_wall, moved_far=far)


def check_unnamed(name: str | None, box: Box | None, score_landed: bool) -> None:
    """A physical removal without the true object's name needs the perceived ``box`` and
    ``score_landed`` (the twin then scores what lands in the bin), or `UsageError`."""
    if name is None and (box is None or not score_landed):
        raise UsageError("a removal without the true object's name needs the perceived box and score_landed")


def remove_physical(scene: Scene, arm: Any, gripper: Any, name: str | None, box: Box | None = None,
                    others: list[Box] | None = None, params: SkillParams | None = None,
                    moved_threshold: float = 0.01, settle_s: float = 3.0, cloud: Any = None,
                    predictor: Predictor | None = None, reobserve: Reobserve | None = None,
                    candidates: list[Grasp] | None = None, truth_track: bool = True,
                    score_landed: bool = False) -> tuple[RemovalOutcome, SkillResult]:
    """Run the removal skill on the twin. ``box``/``others`` are the estimates the skill plans
    with (ground truth when omitted); ``cloud``, ``predictor``, ``reobserve`` and ``candidates``
    go to `twin.skill.skill.remove_object`. ``truth_track``: the skill may check a lift on the
    object's true height (source "truth"); False (perception) leaves it the gripper status
    only. ``name`` (the true object) otherwise only scores the removal.

    ``score_landed`` (perception): the robot side took the detection ``box`` without knowing
    which true object it is, and the twin scores what physically happened — the objects that
    landed in the bin are the removed ones (none: ``dropped``). ``name`` is then the true object
    the detection was linked to for scoring (left out of the disturbance, as always), or None
    when it matched none (a ghost, two boxes seen as one): such a detection is attempted like any
    other and every object counts towards the disturbance."""
    check_unnamed(name, box, score_landed)
    if name is not None:
        scene.check_object(name)
    t_wall, t_sim = time.perf_counter(), scene.time
    box = box if box is not None else scene.true_boxes([name])[0]  # type: ignore[list-item]
    others = others if others is not None else scene.true_boxes([n for n in scene.present if n != name])
    before = {n: scene.pos(n) for n in scene.present if n != name}
    ignored = set(arm.ignore)
    arm.ignore = ignored | {box.name} | ({name} if name is not None else set())
    track = (lambda: scene.pos(name)) if truth_track and name is not None else None
    try:
        res = remove_object(arm, gripper, box, others, params, track=track, cloud=cloud,
                            predictor=predictor, reobserve=reobserve, candidates=candidates)
    finally:
        arm.ignore = ignored  # as it was (a prediction runs inside the removal it predicts)
    candidates_in_bin = [*before, *([name] if name else [])] if score_landed else [str(name)]

    def landed() -> list[str]:
        return [n for n in candidates_in_bin if scene.in_bin(n)]

    if res.success:  # released over the bin: it must land in it
        settle_until(scene, lambda: bool(landed()) and scene.at_rest(names=landed()), BIN_WAIT_S)
        if not landed():
            res.success, res.reason, res.message = False, "dropped", "the object did not land in the bin"
    removed = landed() if res.success else []
    for n in removed:
        scene.delete(n)  # out of the cell (the bin never overflows); wakes the pile
    settled, _ = scene.settle(max_time=settle_s, keep_awake_s=KEEP_AWAKE_S)
    total, moved, far = measure(scene, before, moved_threshold)
    label = removed[0] if removed else (name if name is not None else box.name)  # what was taken
    outcome = RemovalOutcome(label, "physical", res.success, "success" if res.success else res.reason, total,
                             len(moved), moved, settled, scene.time - t_sim, time.perf_counter() - t_wall,
                             res.message, moved_far=far)
    return outcome, res

"""`Rig`: a settled scenario with the sim arm and gripper wired to its scene — the twin as one
object that commands, the gym environment and the emulators build on."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.errors import UsageError
from twin.geometry.box import Box
from twin.robot.interface import GripperCommand, GripperMode
from twin.robot.sim_arm import SimArm
from twin.robot.sim_gripper import SimGripper
from twin.sim.compose import ObjectSpec
from twin.sim.scenarios import Scenario, make_scenario
from twin.sim.scene import Scene
from twin.skill.grasp import top_z
from twin.skill.predict import PredictParams, TwinPredictor
from twin.skill.removal import MODES, RemovalOutcome, check_unnamed, remove_delete, remove_physical
from twin.skill.skill import Reobserve, SkillParams, SkillResult


@dataclass
class Rig:
    scenario: Scenario
    arm: SimArm
    gripper: SimGripper
    last_skill: SkillResult | None = None

    @property
    def scene(self) -> Scene:
        return self.scenario.scene

    @classmethod
    def from_scenario(cls, sc: Scenario, activate: bool = True) -> Rig:
        scene = sc.scene
        arm = SimArm(scene)
        gripper = SimGripper(scene.model, scene.data, scene.gripper_prefix, scene.step)
        scene.controllers.append(gripper.update)
        if activate:
            gripper.activate()
            gripper.set_mode(GripperMode.PINCH)
        return cls(sc, arm, gripper)

    @classmethod
    def build(cls, scenario: str, seed: int, n: int | None = None, target: str | None = None) -> Rig:
        return cls.from_scenario(make_scenario(scenario, seed, n, target, with_robot=True))

    def snapshot(self) -> dict[str, object]:
        """Controller state that the physics snapshot does not hold (commanded joints, the
        gripper's request ramp and phase): plain values copied from the two drivers."""
        keep = (int, float, bool, str, tuple, type(None), np.ndarray, GripperMode, GripperCommand)
        grip = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in vars(self.gripper).items()
                if isinstance(v, keep) and k not in ("model", "data")}
        return {"q_cmd": self.arm.q_cmd.copy(), "gripper": grip}

    def restore(self, state: dict[str, object]) -> None:
        self.arm.q_cmd = np.array(state["q_cmd"])
        self.arm.stop()
        for k, v in state["gripper"].items():  # type: ignore[attr-defined]
            setattr(self.gripper, k, v.copy() if isinstance(v, np.ndarray) else v)

    def top_object(self) -> str:
        """The present object whose highest point is highest."""
        boxes = self.scene.true_boxes()
        if not boxes:
            raise UsageError("the scene holds no objects")
        return max(boxes, key=top_z).name

    def remove_top(self, mode: str = "physical") -> RemovalOutcome:
        return self.remove(self.top_object(), mode)

    def remove(self, name: str | None, mode: str = "physical", box: Box | None = None,
               others: list[Box] | None = None, params: SkillParams | None = None, moved_threshold: float = 0.01,
               predict: PredictParams | None = None, cloud: np.ndarray | None = None,
               reobserve: Reobserve | None = None, truth_track: bool = True,
               score_landed: bool = False) -> RemovalOutcome:
        """Remove ``name`` in ``mode`` (``physical`` or ``delete``) and report the outcome.
        ``box``/``others``: the estimates the skill plans with (ground truth when omitted);
        ``predict``: try the best candidates on a twin first (`twin.skill.predict`).
        ``score_landed`` (perception, physical only): the removal is scored by what lands in the
        bin, ``name`` (the linked true object, for scoring) may then be None (`remove_physical`)."""
        if mode not in MODES:
            raise UsageError(f"unknown removal mode {mode!r}; allowed: {', '.join(MODES)}")
        if name is None and mode == "delete":
            raise UsageError("a deletion needs the true object's name")
        check_unnamed(name, box, score_landed)
        if name is None and predict is not None and predict.mode == "snapshot":
            raise UsageError("snapshot prediction replays the removal on the twin's true state, which needs the "
                             "true object; without it (perception) use the shadow mode")
        if mode == "delete":
            assert name is not None
            return remove_delete(self.scene, name, moved_threshold)
        box = box if box is not None else self.scene.true_boxes([name])[0]  # type: ignore[list-item]
        others = others if others is not None else self.scene.true_boxes([n for n in self.scene.present if n != name])
        predictor = predictor_for(predict, box, others, params, moved_threshold, self.arm.actual_q(),
                                  (self, str(name)))
        outcome, self.last_skill = remove_physical(self.scene, self.arm, self.gripper, name, box, others, params,
                                                   moved_threshold, cloud=cloud, predictor=predictor,
                                                   reobserve=reobserve, truth_track=truth_track,
                                                   score_landed=score_landed)
        return outcome


def predictor_for(predict: PredictParams | None, box: Box, others: list[Box], params: SkillParams | None,
                  moved_threshold: float, q: np.ndarray, snapshot: tuple[Rig, str] | None = None
                  ) -> TwinPredictor | None:
    """The removal skill's predictor (`twin.skill.predict`) for ``predict``: on ``snapshot`` (the
    twin the removal runs in, and the true object's name) in ``snapshot`` mode, else on a shadow
    twin built from the boxes the robot knows (``[box, *others]``, the arm at joints ``q``)."""
    if predict is None:
        return None
    if predict.mode == "snapshot":
        if snapshot is None:
            raise UsageError("snapshot prediction replays the removal on the twin's true state; this world has "
                             "none: use the shadow mode")
        twin, target = snapshot
    else:
        twin, target = shadow_rig([box, *others], np.asarray(q, float)), box.name
    return TwinPredictor(twin, target, box, others, params or SkillParams(), predict, moved_threshold,
                         rebuild=shadow_rig)


def shadow_rig(boxes: list[Box], q: np.ndarray, settle_s: float = 0.5) -> Rig:
    """A twin of the cell built from estimated boxes (each a 140 kg/m³ cuboid), the arm at ``q``;
    the boxes settle briefly (estimates may interpenetrate or float a little)."""
    specs = [ObjectSpec(b.name, tuple(float(s) for s in b.size), tuple(float(v) for v in b.pos),  # type: ignore[arg-type]
                        tuple(float(v) for v in b.quat)) for b in boxes]  # type: ignore[arg-type]
    scene = Scene.build(specs, with_robot=True, sleep=True)
    scene.data.qpos[scene.arm_qadr] = q
    scene.data.ctrl[scene.arm_actuators] = q
    settled, t = scene.settle(max_time=settle_s)
    rig = Rig.from_scenario(Scenario("shadow", 0, scene, boxes[0].name if boxes else "", settled, t))
    rig.arm.q_cmd = np.asarray(q, float).copy()
    return rig

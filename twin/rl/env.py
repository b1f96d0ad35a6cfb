"""`ClutterNav/Removal-v0`: one removal per step, the paper's MDP (Sec. II.D) on the twin.

* Observation: ``Box(0, 1, (N_max, F+1), float32)`` — the features of `twin.rl.features` (the
  ``paper`` set, F = 11, or ``features="extended"``, F = 18) with the validity mask as last
  column (removed / unseen objects are zero rows).
* Action: ``Box(-1, 1, (N_max,), float32)`` — one score per slot; the env removes the
  best-scoring *valid* slot (invalid slots can never be chosen); ``info["slot"]`` is that slot.
* Reward: ``-O_d - 0.1·D_total`` of the removal (`twin.skill.removal`), minus ``failure_penalty`` when a
  physical removal fails (a choice of ours: without it an infeasible object looks free).
* Episode: a seeded scenario — by default the paper's training distribution, random clutters of
  10–35 cuboids — ending when the target is removed or the pile is empty (terminated) or after
  ``max_steps`` (truncated). ``reset(seed=...)`` reproduces the episode; ``options`` may fix
  ``scenario``, ``scenario_seed``, ``objects`` and ``target`` for evaluation.
* ``physics`` (optional): a `twin.sim.offsets.PhysicsOffsets` applied to every scene a reset
  builds — the offset cell of the sim-to-real loop.
* ``mode``: ``delete`` (the paper's removal; the arm is left out of the model, which makes it
  faster) or ``physical`` (the UR5e + 3F removal skill).

The env runs in a `twin.rl.world.World` (``world``): each reset builds a `SimWorld` of the drawn
scenario. A physical removal is `twin.skill.removal.remove_on` on the world's arm and gripper —
the one removal function of every world; `hardware.episode.cell_env.CellEnv` is this env on a
(emulated or real) cell. With ``truth_forbidden`` set (`twin.rl.episode.run_episode` sets it for a
perception-mode episode) every scene a reset builds forbids its truth outside scoring
(`twin.truth`).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from twin.errors import UsageError
from twin.geometry.box import Box
from twin.rl.features import N_MAX, feature_names
from twin.rl.observe import SOURCES, Observation, Observer, obstacle_points
from twin.rl.world import SimWorld, World
from twin.sim.scenarios import ALL_SCENARIOS, Scenario, make_scenario
from twin.skill.predict import PredictParams
from twin.skill.removal import MODES, RemovalOutcome, remove_delete, remove_on
from twin.skill.skill import SkillParams, SkillResult

ENV_ID = "ClutterNav/Removal-v0"


class RemovalEnv(gym.Env[np.ndarray, np.ndarray]):
    metadata = {"render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        mode: str = "delete",
        source: str = "truth",
        scenarios: tuple[str, ...] = ("clutter",),
        objects: tuple[int, int] = (10, 35),
        max_steps: int = 40,
        n_max: int = N_MAX,
        moved_threshold: float = 0.01,
        failure_penalty: float = 1.0,
        noise: bool = False,
        scenario_options: dict[str, Any] | None = None,
        skill: SkillParams | None = None,
        predict: PredictParams | None = None,
        features: str = "paper",
        physics: Any = None,
    ) -> None:
        if mode not in MODES:
            raise UsageError(f"unknown removal mode {mode!r}; allowed: {', '.join(MODES)}")
        if source not in SOURCES:
            raise UsageError(f"unknown source {source!r}; allowed: {', '.join(SOURCES)}")
        for s in scenarios:
            if s not in ALL_SCENARIOS:
                raise UsageError(f"unknown scenario {s!r}; allowed: {', '.join(ALL_SCENARIOS)}")
        if not 1 <= objects[0] <= objects[1] <= n_max:
            raise UsageError(f"objects range {objects} must lie within 1..{n_max}")
        if source == "perception" and mode == "physical" and predict is not None and predict.mode == "snapshot":
            raise UsageError("snapshot prediction plays each candidate on the twin's true state; with source "
                             "perception use the shadow mode (a twin built from the perceived boxes)")
        self.mode, self.source, self.scenarios, self.objects = mode, source, tuple(scenarios), objects
        self.max_steps, self.n_max, self.noise = max_steps, n_max, noise
        self.moved_threshold, self.failure_penalty = moved_threshold, failure_penalty
        self.skill, self.predict = skill, predict  # physical removals: skill parameters, predict-before-act
        self.scenario_options = dict(scenario_options or {})  # e.g. {"ycb_dir": ...} for the ycb scenario
        self.feature_set = features
        self.physics = physics  # a `twin.sim.offsets.PhysicsOffsets`: a cell whose physics differs from the twin's
        self.removal_mode, self.feature_names = mode, feature_names(features)  # recorded with trained weights
        self.observation_space = gym.spaces.Box(0.0, 1.0, (n_max, len(self.feature_names) + 1), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (n_max,), np.float32)
        self.scenario: Scenario | None = None
        self.rig: Any = None
        self.observer: Observer | None = None
        self.world: World | None = None
        self.arm: Any = None  # physical mode: the arm and gripper removals run on (the rig's, on a twin)
        self.gripper: Any = None
        self.last: Observation | None = None
        self.last_outcome: RemovalOutcome | None = None
        self.last_skill: SkillResult | None = None
        self.on_phase: Any = None  # the skill's phase hook (recordings)
        self.truth_forbidden = False  # perception episodes: the scenes built forbid their truth (twin.truth)
        self.steps = 0

    # ---- episode --------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        opts = dict(options or {})
        rng = self.np_random
        name = opts.get("scenario") or self.scenarios[int(rng.integers(len(self.scenarios)))]
        info = ALL_SCENARIOS[name]
        lo, hi = info.allowed_n
        n = opts.get("objects")
        if n is None and name == "clutter":
            n = int(rng.integers(max(lo, self.objects[0]), min(hi, self.objects[1]) + 1))
        sc_seed = int(opts.get("scenario_seed", rng.integers(2**31 - 1)))
        if self.observer is not None:
            self.observer.close()
        physical = self.mode == "physical"
        extra = {k: v for k, v in self.scenario_options.items() if k in info.options}
        self.scenario = make_scenario(name, sc_seed, n, opts.get("target"), with_robot=physical, **extra)
        self.scenario.scene.truth_forbidden = self.truth_forbidden and self.source == "perception"
        if physical:
            from twin.skill.rig import Rig

            self.rig = Rig.from_scenario(self.scenario)
            self.arm, self.gripper = self.rig.arm, self.rig.gripper
        if self.physics is not None:  # the offset cell: its pile settles again under its own physics
            self.physics.apply(self.scenario.scene, self.gripper)
            self.scenario.scene.settle(max_time=2.0)
        self.observer = Observer(self.scenario.scene, self.source, self.n_max, self.noise, seed=sc_seed,
                                 feature_set=self.feature_set)
        self.world = SimWorld(self.scenario, self.observer)
        self.steps = 0
        self.last = self._observe()
        return self.last.obs.copy(), self._info()

    def observe(self) -> Observation:
        """Observe the scene again (after `restore` or any change made from outside): refreshes
        and returns `last`."""
        self.last = self._observe()
        return self.last

    def _observe(self) -> Observation:
        assert self.world is not None
        return self.world.observe()

    def truth_holders(self) -> tuple[object, ...]:
        """What holds truth the robot side must not read in perception mode (`twin.truth`)."""
        return self.world.truth_holders if self.world is not None else ()

    def _info(self, **extra: Any) -> dict[str, Any]:
        assert self.world is not None and self.last is not None
        return {
            "scenario": self.world.scenario_name,
            "scenario_seed": self.world.scenario_seed,
            "target": self.world.target,
            "target_slot": self.last.target_slot,
            **extra,
        }

    def choose(self, action: np.ndarray) -> int:
        """The valid slot with the highest score (ties: lowest slot)."""
        assert self.last is not None
        valid = self.last.valid
        if not valid.any():
            raise UsageError("no valid object left to remove")
        scores = np.where(valid, np.asarray(action, float).reshape(-1)[: self.n_max], -np.inf)
        return int(np.argmax(scores))

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        assert self.world is not None and self.last is not None
        slot = self.choose(action)
        outcome = self.remove_slot(slot)
        self.steps += 1
        target_removed = self.world.target_removed()
        self.last = self._observe()
        reward = outcome.reward - (0.0 if outcome.success else self.failure_penalty)
        terminated = target_removed or not self.last.valid.any()
        truncated = (not terminated) and self.steps >= self.max_steps
        self.last_outcome = outcome
        record = outcome.to_json()
        record.pop("wall_time_s")  # info stays deterministic (gymnasium's checker); timing: last_outcome
        info = self._info(slot=slot, object=outcome.object, outcome=record, target_removed=target_removed)
        return self.last.obs.copy(), float(reward), bool(terminated), bool(truncated), info

    def remove_slot(self, slot: int) -> RemovalOutcome:
        """Remove the object behind ``slot`` in the env's mode (perception: plan from estimates)."""
        assert self.world is not None and self.last is not None
        name = self.last.names[slot]  # the world's name of the slot's object (on a twin: the linked true object)
        if self.mode == "delete":
            assert self.scenario is not None
            if name is None:  # deletion is by true name: a detection that matches none deletes nothing
                return RemovalOutcome(f"slot_{slot}", self.mode, False, "unmatched", 0.0, 0, [])
            return remove_delete(self.scenario.scene, name, self.moved_threshold)
        box = self.last.boxes[slot]
        assert box is not None
        others: list[Box] = [b for i, b in enumerate(self.last.boxes) if b is not None and i != slot]
        cloud = self.last.extras.get("cloud")
        obstacles = obstacle_points(np.asarray(cloud), box) if cloud is not None else None
        outcome, self.last_skill = remove_on(self.world, self.arm, self.gripper, name, box, others, self.skill,
                                             self.moved_threshold, cloud=obstacles,
                                             predictor=self._predictor(name, box, others),
                                             reobserve=self._reobserver(box), on_phase=self.on_phase,
                                             after_skill=self._after_skill)
        if self.rig is not None:
            self.rig.last_skill = self.last_skill
        return outcome

    def _predictor(self, name: str | None, box: Box, others: list[Box]) -> Any:
        """Predict-before-act (``predict``): on the twin's own state (snapshot, truth mode only)
        or a shadow twin of the boxes the robot knows (`twin.skill.rig.predictor_for`)."""
        if self.predict is None:
            return None
        from twin.skill.rig import predictor_for

        snapshot = (self.rig, str(name)) if self.rig is not None and self.source == "truth" else None
        return predictor_for(self.predict, box, others, self.skill, self.moved_threshold,
                             np.asarray(self.arm.actual_q(), float), snapshot)

    def _after_skill(self, skill: SkillResult) -> None:
        """After the skill, before the world settles: nothing on a twin (a hardware cell checks
        its links and syncs its prediction twin here)."""

    def _reobserver(self, box: Box) -> Any:
        """What the skill calls after a push: observe again (same source) and return the
        detection nearest the pushed-at object, and the rest; the arm then plans around them
        (but on a twin in truth mode, around the live poses)."""
        def again() -> tuple[Box, list[Box]]:
            assert self.world is not None
            boxes = [b for b in self._observe().boxes if b is not None]
            if not boxes:
                return box, []
            k = int(np.argmin([np.linalg.norm(b.pos[:2] - box.pos[:2]) for b in boxes]))
            if not self.world.plans_on_truth:
                self.arm.obstacle_boxes = boxes
            return boxes[k], boxes[:k] + boxes[k + 1:]

        return again

    def snapshot(self) -> Any:
        """Physics and controller state, for lookahead (`restore` puts it back)."""
        assert self.scenario is not None
        rig_state = self.rig.snapshot() if self.rig is not None else None
        return self.scenario.scene.snapshot(), rig_state

    def restore(self, snap: Any) -> None:
        assert self.scenario is not None
        scene_snap, rig_state = snap
        self.scenario.scene.restore(scene_snap)
        if self.rig is not None:
            self.rig.restore(rig_state)

    def close(self) -> None:
        if self.observer is not None:
            self.observer.close()


gym.register(id=ENV_ID, entry_point="twin.rl.env:RemovalEnv")

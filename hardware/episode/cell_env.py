"""`CellEnv`: the removal env on a cell — the emulated cell, a real cell, or the twin as one.

`twin.rl.env.RemovalEnv`'s own step (choose the slot, `twin.skill.removal.remove_on` on the
world's arm and gripper, observe again), so `twin.rl.episode.run_episode` runs a hardware episode
with the very loop, removal and record of the twin's: the same `EpisodeResult` / `StepRecord` /
`RemovalOutcome`, compared field by field with the in-process twin of the same scenario and seed.
What differs is the world (`hardware.episode.world`: positions, settling and confirmation) and
the arm: `hardware.episode.shadow.PredictedArm` around `URArm`, whose planner plans around the
boxes the policy saw. ``reset`` observes the world (it cannot be rebuilt); a cell is the scenario
it is.

Faults end the episode with `HardwareFault` (message on one line, the partial result on the
exception): a lost link, a protective stop (unless ``recover``), a refused command (safety
envelope, an obstacle set the planner cannot take), a gripper fault or timeout. Nothing is
commanded after the fault.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from twin.errors import ClutterNavError, MotionRejected
from twin.geometry.box import Box
from twin.rl.env import RemovalEnv
from twin.rl.observe import Observation
from twin.rl.world import World
from twin.skill.predict import PredictParams
from twin.skill.removal import RemovalOutcome
from twin.skill.skill import SkillParams, SkillResult
from twin.truth import TruthLeak


class HardwareFault(ClutterNavError, RuntimeError):
    """The episode stopped on a hardware fault; the message says which and where."""


@dataclass(frozen=True)
class CellConfig:
    max_steps: int = 40
    moved_threshold: float = 0.01  # m
    settle_s: float = 3.0  # s of robot time to wait for the pile to come to rest
    recover: bool = False  # unlock a protective stop and go on, instead of stopping
    predict: PredictParams | None = None  # try the best candidates on a shadow twin of the observed boxes first
    sync_twin: bool = True  # the arm's prediction twin follows each removal (not when it *is* the world: dry run)


def after_failure(arm: Any, step: int, recover: bool) -> None:
    """After a failed pick: a lost link or a protective stop is a fault (the latter recovered
    with ``recover``); a controller program that ended (runtime error, e.g. no IK) is restarted."""
    real = getattr(arm, "real", arm)
    if getattr(real, "dry_run", False):
        return
    if getattr(real, "link_lost", False):
        raise HardwareFault(f"step {step}: connection to the robot lost")
    if real.is_protective_stopped():
        if not recover:
            raise HardwareFault(f"step {step}: protective stop (inspect the cell; --recover unlocks and goes on)")
        if not real.recover():
            raise HardwareFault(f"step {step}: protective stop could not be unlocked")
    if not real.program_running() and not real.recover():
        raise HardwareFault(f"step {step}: the controller program stopped and could not be restarted")


class CellEnv(RemovalEnv):
    """`RemovalEnv` on ``world`` with ``arm`` and ``gripper`` (see the module docstring).
    ``on_observe(obs, cloud)`` sees every observation, ``on_phase`` every phase of the skill."""

    def __init__(self, world: World, arm: Any, gripper: Any, cfg: CellConfig | None = None,
                 params: SkillParams | None = None,
                 on_observe: Callable[[Observation, np.ndarray | None], None] | None = None,
                 on_phase: Callable[[str], None] | None = None) -> None:
        cfg = cfg or CellConfig()
        super().__init__(mode="physical", source=world.source, max_steps=cfg.max_steps,
                         moved_threshold=cfg.moved_threshold, skill=params or SkillParams(), predict=cfg.predict)
        self.world, self.arm, self.gripper, self.cfg = world, arm, gripper, cfg
        self.on_observe, self.on_phase = on_observe, on_phase
        self._name: str | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        gym.Env.reset(self, seed=seed)
        self.steps = 0
        self.last = self._observe()
        return self.last.obs.copy(), self._info()

    def _observe(self) -> Observation:
        assert self.world is not None
        obs = self.world.observe()
        if self.on_observe is not None:
            cloud = obs.extras.get("cloud")
            self.on_observe(obs, None if cloud is None else np.asarray(cloud))
        return obs

    def remove_slot(self, slot: int) -> RemovalOutcome:
        assert self.last is not None
        self._name = self.last.names[slot]
        try:
            return super().remove_slot(slot)
        except (HardwareFault, TruthLeak):
            raise
        except MotionRejected as exc:
            raise HardwareFault(f"step {self.steps}: command refused before sending: {exc}") from exc
        except (ConnectionError, TimeoutError, RuntimeError) as exc:  # gripper faults, ur_rtde errors, lost links
            raise HardwareFault(f"step {self.steps}: {exc}") from exc

    def truth_holders(self) -> tuple[object, ...]:
        """The world's truth and the arm's prediction twin (its simulated poses are no more the
        robot's to read than the world's)."""
        twin = getattr(self.arm, "twin", None)
        return (*super().truth_holders(), *((twin.scene,) if twin is not None else ()))

    def _after_skill(self, skill: SkillResult) -> None:
        if not skill.success:
            after_failure(self.arm, self.steps, self.cfg.recover)
        if self.cfg.sync_twin:
            self.arm.after_removal(self._name, skill.success, self.cfg.settle_s)

    def _predictor(self, name: str | None, box: Box, others: list[Box]) -> Any:
        return super()._predictor(None, box, others)  # a cell has no true state: the shadow twin

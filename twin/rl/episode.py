"""The one episode loop: observe → features → policy → removal, until the target is out, the pile
is empty, the episode is stuck, or a cap — on every world.

``env`` is a `twin.rl.env.RemovalEnv` (the in-process twin; ``clutternav remove``, ``eval``,
``demo``) or `hardware.episode.cell_env.CellEnv` (the same env on the emulated or a real cell;
``clutternav run``): its ``reset`` gives the first observation of its `twin.rl.world.World`, its
``step`` runs one removal (`twin.skill.removal.remove_on`) and observes again, and each step is
recorded here, in one place. In perception mode the whole episode runs with the world's truth
forbidden outside scoring (`twin.truth`): a robot-side read of it raises.

The policy is a plain callable ``policy(observation, feasible, rng) -> slot`` (`Observation`
from `twin.rl.observe`; ``feasible`` the slots offered, `twin.rl.offer`: what the removal skill can
grasp, else what a push would make graspable, never an object that failed while nothing around
it changed), so the twin needs no knowledge of critics. When nothing can be offered the episode
ends as ``stuck`` with the reason. ``on_step`` (optional) sees every step for logging.

Counts: ``removals`` is the number of objects taken out until the target is (the target
included: the paper's "removals to reach the target"); failed attempts are counted apart.
``disturbance_m`` sums D_total over all steps of the episode. ``by_kind`` splits the attempts by
object kind (`object_kind`: ``box``, ``mustard_bottle``, ...), with how many of them removed the
object: the grasp success per kind of object, in mixed piles too.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

import numpy as np

from twin import truth
from twin.rl.env import RemovalEnv
from twin.rl.observe import Observation
from twin.rl.offer import FailureMemory, Feasibility, offer, why_stuck
from twin.rl.world import World
from twin.skill.grasp import GraspParams
from twin.skill.push import PushParams
from twin.skill.skill import SkillParams
from twin.skill.tip import TipParams


class Policy(Protocol):
    """The one policy type: given the observation, the slots the removal skill can take now
    (bool, (n_max,)) and the episode's seeded generator, the slot to remove. The twin's and the
    real cell's episode runners call every policy through it."""

    def __call__(self, obs: Observation, feasible: np.ndarray, rng: np.random.Generator, /) -> int: ...


ENDS = ("target", "empty", "stuck", "cap")


def object_kind(name: str | None) -> str:
    """The kind of an object named ``<kind>_<index>`` by its scenario (``box_07`` -> ``box``,
    ``mustard_bottle_03`` -> ``mustard_bottle``); a name without an index is its own kind, no
    name (a removal scored by what landed, with no object linked) is ``unknown``."""
    return (re.sub(r"_\d+$", "", name) or name) if name else "unknown"


def feasible_slots(obs: Observation, params: GraspParams | None = None,
                   cache: Feasibility | None = None) -> np.ndarray:
    """Slots whose object the removal skill could grasp now (bool, (n_max,))."""
    return (cache or Feasibility(params)).graspable(obs) & obs.valid


@dataclass
class StepRecord:
    slot: int
    object: str
    target_slot: int | None
    outcome: dict[str, Any]
    feasible: int
    decision: dict[str, Any] = field(default_factory=dict)


@dataclass
class EpisodeResult:
    scenario: str
    scenario_seed: int
    policy: str
    mode: str
    source: str
    target: str
    success: bool  # the target was removed
    removals: int  # successful removals until the target (included) or the cap
    attempts: int
    failures: dict[str, int]
    disturbance_m: float
    moved: int
    sim_time_s: float
    wall_time_s: float
    steps: list[StepRecord] = field(default_factory=list)
    error: str = ""
    end: str = ""  # target, empty, stuck, cap
    stuck_reason: str = ""
    stuck_objects: dict[str, str] = field(default_factory=dict)  # when stuck: each remaining object and why
    moved_far: int = 0  # objects moved beyond 5 cm, summed over the steps (the paper's hardware metric)
    pushes: int = 0  # removals that began with a push
    predictions: int = 0  # removals that predicted before acting
    prediction_matches: int = 0  # ... whose predicted success matched what happened
    by_kind: dict[str, dict[str, int]] = field(default_factory=dict)  # object kind -> attempts, removed

    def to_json(self, with_steps: bool = False) -> dict[str, Any]:
        out = asdict(self)
        if not with_steps:
            out.pop("steps")
        return out

    def record(self, rec: StepRecord, obs: Observation, memory: FailureMemory,
               after: Observation | None = None) -> None:
        """Count one step (the one place a step's outcome enters the episode's totals); a failed
        object is remembered so that it is not offered again in an unchanged neighbourhood
        (``obs``, before the step; after a push also ``after``, the pile the step left:
        `twin.rl.offer.FailureMemory.add_after`)."""
        out = rec.outcome
        self.steps.append(rec)
        self.attempts += 1
        tally = self.by_kind.setdefault(object_kind(rec.object), {"attempts": 0, "removed": 0})
        tally["attempts"] += 1
        tally["removed"] += int(bool(out["success"]))
        if out["success"]:
            self.removals += 1
        else:
            self.failures[out["outcome"]] = self.failures.get(out["outcome"], 0) + 1
            memory.add(obs, rec.slot)
            if after is not None and out.get("pushed"):
                memory.add_after(obs, rec.slot, after)
        self.disturbance_m += float(out["disturbance_m"])
        self.moved += int(out["moved"])
        self.moved_far += int(out.get("moved_far", 0))
        self.pushes += int(bool(out.get("pushed")))
        if out.get("prediction"):
            self.predictions += 1
            self.prediction_matches += int(bool(out["prediction"].get("match")))


def run_episode(
    env: RemovalEnv,
    policy: Policy,
    policy_name: str,
    scenario: str,
    scenario_seed: int,
    objects: int | None = None,
    max_steps: int = 40,
    seed: int = 0,
    on_step: Callable[[RemovalEnv, StepRecord], None] | None = None,
    decision_info: Callable[[], dict[str, Any]] | None = None,
    on_start: Callable[[RemovalEnv], None] | None = None,
    before_step: Callable[[RemovalEnv, int, dict[str, Any]], None] | None = None,
    target: str | None = None,
    feasibility: bool = True,
) -> EpisodeResult:
    """One episode on ``env`` (its mode and source) of the given scenario and seed. Hooks for
    logging: ``on_start(env)`` after the reset, ``before_step(env, slot, decision)`` once the
    policy chose, ``on_step(env, record)`` after the removal. ``feasibility=False`` offers the
    policy every valid object (the paper's deletion setting: any object can be deleted)."""
    t0 = time.perf_counter()
    env.max_steps = max_steps
    forbid, env.truth_forbidden = env.truth_forbidden, env.source == "perception"
    try:
        env.reset(seed=seed, options={"scenario": scenario, "scenario_seed": scenario_seed, "objects": objects,
                                      "target": target})
    finally:
        env.truth_forbidden = forbid
    world = env.world
    assert world is not None and env.last is not None
    holders = env.truth_holders() if env.source == "perception" else ()
    try:
        with truth.forbidden(*holders):  # (the reset forbade its scene already: its first observation too)
            return _loop(env, world, policy, policy_name, seed, t0, on_step, decision_info, on_start, before_step,
                         feasibility)
    finally:
        for holder in holders:  # the episode is over: scoring code may read them freely again
            holder.truth_forbidden = False  # type: ignore[attr-defined]


def _loop(env: RemovalEnv, world: World, policy: Policy, policy_name: str, seed: int, t0: float,
          on_step: Callable[[RemovalEnv, StepRecord], None] | None,
          decision_info: Callable[[], dict[str, Any]] | None, on_start: Callable[[RemovalEnv], None] | None,
          before_step: Callable[[RemovalEnv, int, dict[str, Any]], None] | None, feasibility: bool) -> EpisodeResult:
    if on_start is not None:
        on_start(env)
    rng = np.random.default_rng([seed, world.scenario_seed])
    res = EpisodeResult(world.scenario_name, world.scenario_seed, policy_name, env.mode, env.source,
                        world.target or "", success=False, removals=0, attempts=0, failures={}, disturbance_m=0.0,
                        moved=0, sim_time_s=0.0, wall_time_s=0.0)
    sim0 = world.time()
    skill = env.skill
    physical = env.mode == "physical"
    judge = Feasibility(skill.grasp if skill else None, (skill.push if skill else PushParams()) if physical else None,
                        tip=(skill.tip if skill else TipParams()) if physical else None,
                        extended=(skill.extended if skill else SkillParams().extended) if physical else None)
    memory = FailureMemory()
    try:
        done = False
        while not done:
            obs = env.last
            assert obs is not None
            if not obs.valid.any():
                res.end = "empty"
                break
            feas, stuck = offer(obs, judge, memory, env.mode, feasibility)
            if stuck:
                res.end, res.stuck_reason = "stuck", stuck
                res.stuck_objects = why_stuck(obs, judge, memory)
                break
            slot = int(policy(obs, feas, rng))
            decision = decision_info() if decision_info else {}
            if before_step is not None:
                before_step(env, slot, decision)
            scores = np.full(env.n_max, -1.0, np.float32)
            scores[slot] = 1.0
            _, _, term, trunc, info = env.step(scores)
            rec = StepRecord(slot, info["object"], obs.target_slot, info["outcome"], int(feas.sum()), decision)
            res.record(rec, obs, memory, env.last)
            if on_step is not None:
                on_step(env, rec)
            done = term or trunc
            res.success = bool(info["target_removed"])
            if done:
                res.end = "target" if res.success else ("empty" if term else "cap")
    except BaseException as exc:  # the partial result travels with the error (a hardware fault)
        res.error = res.error or " ".join(str(exc).split())
        res.wall_time_s = time.perf_counter() - t0
        exc.result = res  # type: ignore[attr-defined]
        raise
    res.sim_time_s = world.time() - sim0
    res.wall_time_s = time.perf_counter() - t0
    return res

"""A ClutterNav episode on hardware: observe → policy → `twin.skill.skill.remove_object` on the real arm.

The loop is `twin.rl.episode.run_episode`'s, with the world seen through `hardware.episode.world` instead of
an in-process scene, and the removal skill running on the hardware drivers (wrapped by
`hardware.episode.shadow` for the twin's prediction). The record is the same `EpisodeResult` /
`StepRecord` / `RemovalOutcome`, so a run against the emulator compares field by field with
the in-process twin of the same scenario and seed.

Disturbance after a removal: with the twin's truth (emulated cell), the other objects' true
centroids before the pick and once the pile is at rest again (polled, at most ``settle_s`` of
sim time), as `twin.skill.removal.measure`; on a real cell (`CameraWorld`), perceived centroids of the
same physical objects, identified across observations by `hardware.episode.identity` (gated assignment
on centroid and size, the picked object expected to vanish; one that vanished unexpectedly counts
as moved by ``match_gate``; appearances and unexpected vanishings are in ``identity`` of the step's
outcome). There a success is also confirmed by perception: after release the picked object must
be gone from the pile region, otherwise the outcome is ``dropped``.

Faults end the episode with `HardwareFault` (message on one line): a lost link, a protective
stop (unless ``recover``), a refused command (safety envelope), a gripper fault or timeout.
Nothing is commanded after the fault.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hardware.episode.bin_check import BinRegion
from hardware.episode.identity import disturbance, pile_region, removal_confirmed
from hardware.episode.world import CameraWorld, Frame, LocalWorld, World, observe
from twin.geometry.box import Box
from twin.rl.episode import EpisodeResult, Policy, StepRecord
from twin.rl.observe import Observation, obstacle_points
from twin.rl.offer import FailureMemory, Feasibility, offer
from twin.robot.interface import MotionRejected
from twin.skill.predict import PredictParams, TwinPredictor
from twin.skill.removal import RemovalOutcome
from twin.skill.rig import shadow_rig
from twin.skill.skill import SkillParams, SkillResult, remove_object


class HardwareFault(RuntimeError):
    """The episode stopped on a hardware fault; the message says which and where."""


@dataclass
class EpisodeConfig:
    source: str = "truth"  # "truth" (twin only) or "perception"
    max_steps: int = 40
    moved_threshold: float = 0.01  # m
    settle_s: float = 3.0  # s of sim time to wait for the pile to come to rest
    match_gate: float = 0.05  # m
    recover: bool = False  # unlock a protective stop and go on, instead of stopping
    seed: int = 0  # policy rng: default_rng([seed, scenario_seed]) as run_episode
    predict: PredictParams | None = None  # try the best candidates on a shadow twin of the observed boxes first
    bin: BinRegion | None = None  # real cell: a released object must also be seen arriving in the bin (when in view)


def _after_failure(arm: Any, step: int, recover: bool) -> None:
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


def perceived_positions(world: CameraWorld, match_gate: float, expect_gone: str | None = None,
                        robot_q: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """One perception observation of a real cell: tracked name -> centroid (base frame, m);
    ``expect_gone`` names the object just removed (expected to vanish)."""
    if expect_gone is not None and expect_gone.startswith("obj_"):
        world.expected_gone = {int(expect_gone[4:])}
    obs, _ = observe(world, "perception", match_gate=match_gate, robot_q=robot_q)
    return {n: b.pos for n, b in zip(obs.names, obs.boxes, strict=True) if n is not None and b is not None}


def confirm_on_camera(world: CameraWorld, name: str, before: dict[str, np.ndarray], picked: np.ndarray,
                      after: dict[str, np.ndarray]) -> bool:
    """After release, the picked object ``name`` is not seen in the pile region (the xy bounds of
    the pile before the pick, 5 cm margin): neither tracked there nor reappeared there."""
    upd = world.last_update
    if upd is None or not name.startswith("obj_"):
        return True
    region = pile_region(np.array([*before.values(), picked]).reshape(-1, 3))
    pos = np.array([after[f"obj_{int(i)}"] for i in upd.ids]).reshape(-1, 3)
    return removal_confirmed(int(name[4:]), upd, pos, region)


def seen_in_bin(world: CameraWorld, region: BinRegion | None, before: Frame | None) -> bool:
    """The last observation shows something arriving in the bin since the frame ``before``; True
    when there is nothing to check (no bin given, no earlier frame, or the bin out of view)."""
    after = world.last_frame
    if region is None or before is None or after is None or not region.in_view(after.camera):
        return True
    return region.seen_arriving(region.points(*before), region.points(*after))


def _q(arm: Any) -> np.ndarray:
    """The arm's measured joints (rad): what the self-filter poses the kinematic copy at."""
    return np.asarray(arm.actual_q(), dtype=float)


def _measure(before: dict[str, np.ndarray], after: dict[str, np.ndarray], threshold: float) -> tuple[float, list[str]]:
    total, moved = 0.0, []
    for n, p0 in before.items():
        if n in after:
            d = float(np.linalg.norm(after[n] - p0))
            total += d
            if d > threshold:
                moved.append(n)
    return total, moved


def run_hardware_episode(arm: Any, gripper: Any, world: World, policy: Policy, policy_name: str,
                         cfg: EpisodeConfig, params: SkillParams | None = None,
                         on_observe: Callable[[Observation, np.ndarray | None], None] | None = None,
                         on_step: Callable[[StepRecord], None] | None = None,
                         on_phase: Callable[[str], None] | None = None) -> EpisodeResult:
    """One episode; raises `HardwareFault` on a fault (the partial result is on the exception)."""
    t0 = time.perf_counter()
    scenario = getattr(world, "scenario", "real")
    sc_seed = int(getattr(world, "seed", 0))
    rng = np.random.default_rng([cfg.seed, sc_seed])
    target = world.target or ""
    res = EpisodeResult(scenario, sc_seed, policy_name, "physical", cfg.source, target, False, 0, 0, {}, 0.0, 0,
                        0.0, 0.0)

    def positions() -> dict[str, np.ndarray]:
        if not isinstance(world, CameraWorld):
            truth, removed, _ = world.truth()
            return {n: b.pos for n, b in truth.items() if n not in removed}
        return perceived_positions(world, cfg.match_gate, robot_q=_q(arm))

    removed_ok: set[str] = set()
    skill_params = params or SkillParams()
    judge, memory = Feasibility(skill_params.grasp, skill_params.push, tip=skill_params.tip), FailureMemory()
    try:
        obs, cloud = observe(world, cfg.source, match_gate=cfg.match_gate, robot_q=_q(arm))
        if on_observe:
            on_observe(obs, cloud)
        for step in range(cfg.max_steps):
            if not obs.valid.any():
                res.end = "empty"
                break
            feas, stuck = offer(obs, judge, memory, "physical")
            if stuck:
                res.end, res.stuck_reason = "stuck", stuck
                break
            slot = int(policy(obs, feas, rng))
            name = obs.names[slot] or f"slot_{slot}"
            box = obs.boxes[slot]
            assert box is not None
            others: list[Box] = [b for i, b in enumerate(obs.boxes) if b is not None and i != slot]
            before = {n: p for n, p in positions().items() if n != name}
            bin_before = world.last_frame if isinstance(world, CameraWorld) else None
            track = None if isinstance(world, CameraWorld) else (lambda n=name: world.pos(n))  # type: ignore[misc, union-attr]
            t_step = time.perf_counter()
            if hasattr(arm, "ignore"):
                arm.ignore = {name}  # the twin's planner does not avoid the object it picks
            obstacles = obstacle_points(cloud, box) if cloud is not None else None
            predictor = None
            if cfg.predict is not None:  # the shadow twin: built from what the robot observed
                shadow = shadow_rig([box, *others], np.asarray(arm.actual_q(), float))
                predictor = TwinPredictor(shadow, box.name, box, others, skill_params,
                                          replace(cfg.predict, mode="shadow"), cfg.moved_threshold,
                                          rebuild=shadow_rig)

            def again(seen: Box = box) -> tuple[Box, list[Box]]:  # after a push: observe afresh
                o, _ = observe(world, cfg.source, match_gate=cfg.match_gate, robot_q=_q(arm))
                bs = [b for b in o.boxes if b is not None]
                k = int(np.argmin([np.linalg.norm(b.pos[:2] - seen.pos[:2]) for b in bs])) if bs else -1
                return (bs[k], bs[:k] + bs[k + 1:]) if bs else (seen, [])

            try:
                skill: SkillResult = remove_object(arm, gripper, box, others, skill_params, track=track,
                                                   on_phase=on_phase, cloud=obstacles, predictor=predictor,
                                                   reobserve=again)
            except MotionRejected as exc:
                raise HardwareFault(f"step {step}: command refused before sending: {exc}") from exc
            except (ConnectionError, TimeoutError) as exc:
                raise HardwareFault(f"step {step}: {exc}") from exc
            except RuntimeError as exc:  # gripper faults, ur_rtde errors
                raise HardwareFault(f"step {step}: {exc}") from exc
            finally:
                if hasattr(arm, "ignore"):
                    arm.ignore = set()
            if not skill.success:
                _after_failure(arm, step, cfg.recover)
            if hasattr(arm, "after_removal") and not isinstance(world, LocalWorld):
                arm.after_removal(name, skill.success, cfg.settle_s)
            settled = world.wait_settled(name, skill.success, cfg.settle_s)
            success, reason, ident = skill.success, skill.reason, None
            if isinstance(world, CameraWorld):
                after = perceived_positions(world, cfg.match_gate, expect_gone=name if skill.success else None,
                                            robot_q=_q(arm))
                total, moved, _gone = disturbance(before, after, cfg.moved_threshold, cfg.match_gate)
                if success and not confirm_on_camera(world, name, before, box.pos, after):
                    success, reason = False, "dropped"  # perception still sees it on the pile
                elif success and not seen_in_bin(world, cfg.bin, bin_before):
                    success, reason = False, "dropped"  # gone from the pile, but not seen arriving in the bin
                upd = world.last_update
                if upd is not None:
                    ident = {"appeared": [f"obj_{i}" for i in upd.appeared],
                             "vanished_unexpectedly": [f"obj_{i}" for i in upd.unexpected]}
            else:
                total, moved = _measure(before, positions(), cfg.moved_threshold)
            if success:
                removed_ok.add(name)
            outcome = RemovalOutcome(name, "physical", success, "success" if success else reason,
                                     total, len(moved), moved, settled, 0.0, time.perf_counter() - t_step,
                                     skill.message, "true centroids from the twin" if not isinstance(world, CameraWorld)
                                     else "perceived centroids")
            outcome.attempts, outcome.pushed = len(skill.attempts), skill.push is not None
            if skill.prediction is not None:
                guess = skill.prediction.get("predicted") or {}
                outcome.prediction = {k: v for k, v in skill.prediction.items() if k != "wall_s"} | {
                    "match": bool(guess) and guess.get("success") == success}
            out = outcome.to_json()
            out.pop("wall_time_s")
            if ident is not None:
                out["identity"] = ident
            rec = StepRecord(slot, name, obs.target_slot, out, int(feas.sum()))
            res.steps.append(rec)
            res.attempts += 1
            res.removals += int(success)
            if not success:
                res.failures[reason] = res.failures.get(reason, 0) + 1
                memory.add(obs, slot)
            res.pushes += int(skill.push is not None)
            if outcome.prediction is not None:
                res.predictions += 1
                res.prediction_matches += int(outcome.prediction["match"])
            res.disturbance_m += total
            res.moved += len(moved)
            if on_step:
                on_step(rec)
            res.success = bool(target) and target in removed_ok
            if res.success:
                res.end = "target"
                break
            obs, cloud = observe(world, cfg.source, match_gate=cfg.match_gate, robot_q=_q(arm))
            if on_observe:
                on_observe(obs, cloud)
    except HardwareFault as exc:
        res.error = str(exc)
        res.wall_time_s = time.perf_counter() - t0
        exc.result = res  # type: ignore[attr-defined]
        raise
    res.end = res.end or "cap"
    res.wall_time_s = time.perf_counter() - t0
    return res

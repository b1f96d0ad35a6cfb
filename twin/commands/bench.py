"""`clutternav bench scene|removal`: speed of the twin, printed as numbers and ratios.

* ``scene`` — physics steps per second and real-time factor of the 30-cuboid clutter with the
  arm and gripper present, next to the boxes alone, with sleeping on and off (one core).
* ``removal`` — a physical removal of the top object of the 30-cuboid clutter (median over
  seeds): wall time, real-time factor, the share of wall time in IK planning and in grasp
  ranking; the same with predict-before-act on (``--predict K`` candidates, snapshot mode);
  and a deletion removal's wall time next to the paper code's 155 ms median (FACTS.md).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from typing import Any

PAPER_DELETE_MEDIAN_S = 0.155  # the paper's PyBullet code, random clutter of 30 (FACTS.md)


def add_args(p: argparse.ArgumentParser) -> None:
    """Benchmarks of the twin (scene stepping, removals)."""
    p.add_argument("which", choices=("scene", "removal"))
    from twin.args import int_range

    p.add_argument("--seeds", type=int_range(1, 100), default=5, help="scenes to average over (1..100)")
    p.add_argument("--steps", type=int_range(1, 10**7), default=2000,
                   help="physics steps per scene measurement (1..10000000)")
    p.add_argument("--predict", type=int_range(0, 20), default=3, metavar="K",
                   help="removal: candidates tried before acting in the second pass (0: skip that pass)")
    p.add_argument("--all-cores", action="store_true", help="do not pin the process to one core")
    p.add_argument("--json", action="store_true")


def _pin() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def bench_scene(seeds: int, steps: int) -> dict[str, Any]:
    import mujoco

    from twin.sim.scenarios import make_scenario

    out: dict[str, Any] = {}
    for robot in (True, False):
        for sleep in (True, False):
            rates = []
            for seed in range(seeds):
                sc = make_scenario("clutter", seed, with_robot=robot, sleep=sleep)
                m, d = sc.scene.model, sc.scene.data
                t = time.perf_counter()
                mujoco.mj_step(m, d, steps)
                rates.append(steps / (time.perf_counter() - t))
            rate = statistics.median(rates)
            key = f"{'arm_gripper' if robot else 'boxes_only'}_{'sleep' if sleep else 'awake'}"
            out[key] = {"steps_per_s": round(rate), "real_time_factor": round(rate * m.opt.timestep, 2)}
    for state in ("sleep", "awake"):
        out[f"arm_cost_ratio_{state}"] = round(
            out[f"boxes_only_{state}"]["steps_per_s"] / out[f"arm_gripper_{state}"]["steps_per_s"], 2
        )
    return out


def _physical(seed: int, predict: int) -> dict[str, Any]:
    import twin.skill.skill as skill_module
    from twin.skill.predict import PredictParams
    from twin.skill.rig import Rig

    rig = Rig.build("clutter", seed)
    name = rig.top_object()
    ranking = [0.0]
    rank = skill_module.rank_grasps

    def timed(*a: Any, **k: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return rank(*a, **k)
        finally:
            ranking[0] += time.perf_counter() - t0

    skill_module.rank_grasps = timed  # type: ignore[assignment]
    try:
        ik0, t = rig.arm.ik_time_s, time.perf_counter()
        out = rig.remove(name, "physical", predict=PredictParams(candidates=predict) if predict else None)
        wall = time.perf_counter() - t
    finally:
        skill_module.rank_grasps = rank  # type: ignore[assignment]
    return {"seed": seed, "object": name, "outcome": out.outcome, "wall_s": wall, "sim_s": out.sim_time_s,
            "rtf": out.sim_time_s / wall, "ik_share": (rig.arm.ik_time_s - ik0) / wall,
            "ranking_share": ranking[0] / wall, "disturbance_m": out.disturbance_m}


def _summary(phys: list[dict[str, Any]]) -> dict[str, Any]:
    def med(key: str) -> float:
        return float(statistics.median(float(p[key]) for p in phys))

    return {"median_wall_s": round(med("wall_s"), 3), "median_sim_s": round(med("sim_s"), 2),
            "median_real_time_factor": round(med("rtf"), 2), "median_ik_share": round(med("ik_share"), 3),
            "median_ranking_share": round(med("ranking_share"), 3),
            "successes": sum(p["outcome"] == "success" for p in phys), "runs": phys}


def bench_removal(seeds: int, predict: int = 3) -> dict[str, Any]:
    from twin.sim.scenarios import make_scenario
    from twin.skill.removal import remove_delete

    phys = [_physical(seed, 0) for seed in range(seeds)]
    pred = [_physical(seed, predict) for seed in range(seeds)] if predict else []
    deletes: list[float] = []
    for seed in range(seeds):
        sc = make_scenario("clutter", seed, with_robot=False)
        for victim in sc.scene.present[::6]:
            s2 = sc.scene.snapshot()
            deletes.append(remove_delete(sc.scene, victim).wall_time_s)
            sc.scene.restore(s2)
    d_med = statistics.median(deletes)
    extra: dict[str, Any] = {}
    if pred:
        off, on = _summary(phys), _summary(pred)
        extra["physical_predict"] = {**on, "candidates": predict,
                                     "wall_ratio_to_off": round(on["median_wall_s"] / off["median_wall_s"], 2)}
    return {
        "physical": _summary(phys),
        **extra,
        "delete": {
            "median_wall_s": round(d_med, 4),
            "removals": len(deletes),
            "paper_median_s": PAPER_DELETE_MEDIAN_S,
            "ratio_to_paper": round(d_med / PAPER_DELETE_MEDIAN_S, 3),
        },
    }


def run(args: argparse.Namespace) -> dict[str, Any]:
    from twin.errors import UsageError

    if not 1 <= args.seeds <= 100:
        raise UsageError(f"--seeds must be in 1..100, got {args.seeds}")
    if not 1 <= args.steps <= 10**7:
        raise UsageError(f"--steps must be in 1..10000000, got {args.steps}")
    if not 0 <= args.predict <= 20:
        raise UsageError(f"--predict must be in 0..20 candidates, got {args.predict}")
    if not args.all_cores:
        _pin()
    result = (bench_scene(args.seeds, args.steps) if args.which == "scene"
              else bench_removal(args.seeds, args.predict))
    if not args.json:  # the human form is the record too (`--json` prints it through the CLI)
        from twin.stdout import write_record

        write_record(result)
    return result

"""`clutternav bench scene|removal`: speed of the twin, printed as numbers and ratios.

* ``scene`` — physics steps per second and real-time factor of the 30-cuboid clutter with the
  arm and gripper present, next to the boxes alone, with sleeping on and off (one core).
* ``removal`` — a physical removal of the top object of the 30-cuboid clutter (median over
  seeds): wall time, real-time factor, the share of wall time in IK planning versus physics;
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
    p.add_argument("--seeds", type=int, default=5, help="scenes to average over")
    p.add_argument("--steps", type=int, default=2000, help="physics steps per scene measurement")
    p.add_argument("--all-cores", action="store_true", help="do not pin the process to one core")
    p.add_argument("--json", action="store_true")


def _pin() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def bench_scene(seeds: int, steps: int) -> dict[str, Any]:
    import mujoco

    from twin.scenarios import make_scenario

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


def bench_removal(seeds: int) -> dict[str, Any]:
    from twin.removal import remove_delete
    from twin.rig import Rig
    from twin.scenarios import make_scenario

    phys: list[dict[str, Any]] = []
    deletes: list[float] = []
    for seed in range(seeds):
        rig = Rig.build("clutter", seed)
        name = rig.top_object()
        snap = rig.scene.snapshot()
        physics0 = rig.arm.ik_time_s
        t = time.perf_counter()
        out = rig.remove(name, "physical")
        wall = time.perf_counter() - t
        ik = rig.arm.ik_time_s - physics0
        phys.append(
            {
                "seed": seed,
                "object": name,
                "outcome": out.outcome,
                "wall_s": wall,
                "sim_s": out.sim_time_s,
                "rtf": out.sim_time_s / wall,
                "ik_share": ik / wall,
                "disturbance_m": out.disturbance_m,
            }
        )
        sc = make_scenario("clutter", seed, with_robot=False)
        del snap
        for victim in sc.scene.present[::6]:
            s2 = sc.scene.snapshot()
            deletes.append(remove_delete(sc.scene, victim).wall_time_s)
            sc.scene.restore(s2)

    def med(key: str) -> float:
        return float(statistics.median(float(p[key]) for p in phys))

    d_med = statistics.median(deletes)
    return {
        "physical": {
            "median_wall_s": round(med("wall_s"), 3),
            "median_sim_s": round(med("sim_s"), 2),
            "median_real_time_factor": round(med("rtf"), 2),
            "median_ik_share": round(med("ik_share"), 3),
            "successes": sum(p["outcome"] == "success" for p in phys),
            "runs": phys,
        },
        "delete": {
            "median_wall_s": round(d_med, 4),
            "removals": len(deletes),
            "paper_median_s": PAPER_DELETE_MEDIAN_S,
            "ratio_to_paper": round(d_med / PAPER_DELETE_MEDIAN_S, 3),
        },
    }


def run(args: argparse.Namespace) -> dict[str, Any]:
    if not args.all_cores:
        _pin()
    result = bench_scene(args.seeds, args.steps) if args.which == "scene" else bench_removal(args.seeds)
    if not args.json:
        import json

        print(json.dumps(result, indent=2))
    return result

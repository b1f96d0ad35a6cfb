"""Speed of YCB scenes: physics steps per second of a settled pile with arm and gripper, and the
real-time factor (simulated / wall seconds) of physical removals of the top object.

    python benchmarks/bench_ycb.py [--ycb-dir DIR] [--objects 30] [--seed 0] [--steps 2000]
                                   [--removals 3] [--json]

The YCB folder defaults to ``$CLUTTERNAV_YCB_DIR`` or ../shared/ycb beside the project. Steps are
timed twice: with the settled pile asleep (MuJoCo 4 sleeping, what an episode sees between
removals) and with every object woken each 50 steps (the worst case, everything awake).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

from twin.sim.scenarios import make_scenario
from twin.sim.ycb import ENV_DIR
from twin.skill.rig import Rig


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default_dir = os.environ.get(ENV_DIR) or str(Path(__file__).resolve().parents[1] / "../shared/ycb")
    ap.add_argument("--ycb-dir", default=default_dir)
    ap.add_argument("--objects", type=int, default=30)
    ap.add_argument("--objects-list", default=None, help="YCB names or a preset (default: paper)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--removals", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    t0 = time.perf_counter()
    sc = make_scenario("ycb", args.seed, args.objects, with_robot=True, ycb_dir=args.ycb_dir,
                       objects=args.objects_list)
    build_s = time.perf_counter() - t0
    scene = sc.scene
    out: dict[str, Any] = {"objects": args.objects, "seed": args.seed, "ngeom": int(scene.model.ngeom),
                           "build_and_settle_s": round(build_s, 2), "settled": sc.settled}
    rig = Rig.from_scenario(sc)
    snap = scene.snapshot()
    t0 = time.perf_counter()
    scene.step(args.steps)
    out["steps_per_s_asleep"] = round(args.steps / (time.perf_counter() - t0))
    scene.restore(snap)
    t0 = time.perf_counter()
    for _ in range(args.steps // 50):
        scene.wake()
        scene.step(50)
    out["steps_per_s_awake"] = round(args.steps / (time.perf_counter() - t0))
    scene.restore(snap)
    removals = []
    for _ in range(args.removals):
        name = rig.top_object()
        t_sim, t_wall = scene.time, time.perf_counter()
        res = rig.remove(name, "physical")
        wall = time.perf_counter() - t_wall
        removals.append({"object": name, "outcome": res.outcome, "sim_s": round(scene.time - t_sim, 2),
                         "wall_s": round(wall, 2), "real_time_factor": round((scene.time - t_sim) / wall, 2)})
        if not res.success:
            rig.remove(name, "delete")
    out["removals"] = removals
    out["warnings"] = scene.warnings()
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"ycb seed {args.seed}: {args.objects} objects, {out['ngeom']} geoms, built and settled in "
          f"{build_s:.1f} s (settled: {sc.settled})")
    print(f"  steps/s with arm + gripper: {out['steps_per_s_asleep']} (pile asleep), "
          f"{out['steps_per_s_awake']} (all awake)")
    for r in removals:
        print(f"  physical removal of {r['object']}: {r['outcome']}, {r['sim_s']} s simulated in {r['wall_s']} s "
              f"(real-time factor {r['real_time_factor']})")
    print(f"  MuJoCo warnings: {out['warnings'] or 'none'}")


if __name__ == "__main__":
    main()

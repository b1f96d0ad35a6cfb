"""Speed of YCB scenes: physics steps per second of a settled pile with arm and gripper, and the
real-time factor (simulated / wall seconds) of physical removals of the top object.

    python benchmarks/bench_ycb.py [--ycb-dir DIR] [--objects 30] [--seed 0] [--steps 2000]
                                   [--removals 3] [--alone KIND,...] [--alone-seeds 4] [--json]

The YCB folder defaults to ``$CLUTTERNAV_YCB_DIR`` or ../shared/ycb beside the project. Steps are
timed twice: with the settled pile asleep (MuJoCo 4 sleeping, what an episode sees between
removals) and with every object woken each 50 steps (the worst case, everything awake).
``--alone hammer,mustard_bottle,...`` also removes each kind alone on the table (one object,
seeds 0 .. ``--alone-seeds`` − 1) and counts the successes.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

from twin.errors import UsageError
from twin.sim.scenarios import make_scenario
from twin.sim.ycb import ENV_DIR, find_objects, resolve_dir, short_name
from twin.skill.rig import Rig
from twin.stdout import print_record


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default_dir = os.environ.get(ENV_DIR) or str(Path(__file__).resolve().parents[1] / "../shared/ycb")
    ap.add_argument("--ycb-dir", default=default_dir)
    ap.add_argument("--objects", type=int, default=30)
    ap.add_argument("--objects-list", default=None, help="YCB names or a preset (default: paper)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--removals", type=int, default=3)
    ap.add_argument("--alone", default="", help="comma-separated YCB kinds removed alone on the table")
    ap.add_argument("--alone-seeds", type=int, default=4)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.alone_seeds < 1 or args.removals < 0 or args.steps < 50:
        ap.error("--alone-seeds must be >= 1, --removals >= 0, --steps >= 50")
    kinds = [k for k in args.alone.split(",") if k]
    try:  # every name and the folder checked before the pile is built
        known = find_objects(resolve_dir(args.ycb_dir))
    except UsageError as exc:
        ap.error(str(exc))
    unknown = [k for k in kinds if short_name(k) not in known]
    if unknown:
        ap.error(f"--alone: unknown YCB object(s) {', '.join(unknown)}; found: {', '.join(known)}")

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
    out["alone"] = [_alone(kind, s, args.ycb_dir) for kind in kinds for s in range(args.alone_seeds)]
    if args.json:
        print_record(out, indent=2)
        return
    print(f"ycb seed {args.seed}: {args.objects} objects, {out['ngeom']} geoms, built and settled in "
          f"{build_s:.1f} s (settled: {sc.settled})")
    print(f"  steps/s with arm + gripper: {out['steps_per_s_asleep']} (pile asleep), "
          f"{out['steps_per_s_awake']} (all awake)")
    for r in removals:
        print(f"  physical removal of {r['object']}: {r['outcome']}, {r['sim_s']} s simulated in {r['wall_s']} s "
              f"(real-time factor {r['real_time_factor']})")
    print(f"  MuJoCo warnings: {out['warnings'] or 'none'}")
    if out["alone"]:
        ok = sum(a["success"] for a in out["alone"])
        print(f"  alone on the table: {ok} / {len(out['alone'])} succeeded")
        for a in out["alone"]:
            print(f"    {a['kind']} seed {a['seed']}: {a['outcome']}, {a['sim_s']} s simulated in {a['wall_s']} s")


def _alone(kind: str, seed: int, ycb_dir: str) -> dict[str, Any]:
    """One physical removal of a single object of ``kind`` dropped on the empty table."""
    rig = Rig.from_scenario(make_scenario("ycb", seed, 1, with_robot=True, ycb_dir=ycb_dir, objects=kind))
    name = rig.scene.present[0]
    t_sim, t_wall = rig.scene.time, time.perf_counter()
    res = rig.remove(name, "physical")
    return {"kind": kind, "seed": seed, "object": name, "success": bool(res.success), "outcome": res.outcome,
            "sim_s": round(rig.scene.time - t_sim, 2), "wall_s": round(time.perf_counter() - t_wall, 2)}


if __name__ == "__main__":
    main()

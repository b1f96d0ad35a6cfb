"""`clutternav scene`: build a scenario, settle it, print it (and record it in Rerun)."""

from __future__ import annotations

import argparse
import time
from typing import Any

from twin import args as types
from twin.sim.scenarios import ALL_SCENARIOS, Scenario, make_scenario


def add_ycb_args(p: argparse.ArgumentParser) -> None:
    """The ``ycb`` scenario's options (shared by every command that builds scenes)."""
    from twin.sim.ycb import ENV_DIR, PRESETS

    presets = "; ".join(f"{k}: {','.join(v)}" for k, v in PRESETS.items())
    p.add_argument("--ycb-dir", default=None, help=f"folder of YCB models for --scenario ycb (default: ${ENV_DIR})")
    p.add_argument("--objects-list", default=None,
                   help=f"ycb: comma-separated YCB object names or a preset ({presets}; the default)")
    p.add_argument("--density", type=types.float_range(0, lo_open=True, unit="kg/m^3"), default=None,
                   help="ycb: density kg/m^3 for every object (default: the URDF / YCB data-sheet mass)")


def ycb_options(args: argparse.Namespace) -> dict[str, Any]:
    """Scenario options from the parsed ``--ycb-*`` arguments (None = not given)."""
    return {"ycb_dir": args.ycb_dir, "objects": args.objects_list, "density": args.density}


def add_args(p: argparse.ArgumentParser) -> None:
    """Build, settle and print a scenario."""
    p.add_argument("--scenario", required=True, help=f"one of: {', '.join(ALL_SCENARIOS)}")
    p.add_argument("--seed", type=types.seed, default=0)
    p.add_argument("--objects", type=int, default=None, help="object count (scenario default)")
    p.add_argument("--target", type=types.non_empty, default=None,
                   help="target object name, or for ycb an object kind such as hammer (default: seeded choice)")
    p.add_argument("--no-robot", action="store_true", help="the pile alone, without arm and gripper")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--rrd", default=None, help="write a Rerun recording of the settled scene")
    add_ycb_args(p)


def scene_record(sc: Scenario) -> dict[str, Any]:
    scene = sc.scene
    return {
        "scenario": sc.name,
        "seed": sc.seed,
        "target": sc.target,
        "settled": sc.settled,
        "settle_time_s": round(sc.settle_time_s, 4),
        "table_height": scene.table_height(),
        "objects": [
            {"name": b.name, "size": [round(float(v), 5) for v in b.size],
             "pos": [round(float(v), 5) for v in b.pos], "quat": [round(float(v), 6) for v in b.quat]}
            for b in scene.true_boxes()
        ],
    }


def run(args: argparse.Namespace) -> dict[str, Any]:
    from twin.io import check_writable

    rrd = check_writable(args.rrd, ".rrd", what="--rrd") if args.rrd is not None else None
    t0 = time.perf_counter()
    sc = make_scenario(args.scenario, args.seed, args.objects, args.target, with_robot=not args.no_robot,
                       **ycb_options(args))
    out = scene_record(sc)
    out["wall_time_s"] = round(time.perf_counter() - t0, 3)
    if rrd is not None:
        from twin.viz.recording import record_scene

        record_scene(sc.scene, rrd, target=sc.target)
    if not args.json:
        state = "settled" if sc.settled else "NOT settled"
        print(f"{sc.name} seed {sc.seed}: {len(out['objects'])} objects, target {sc.target}, "
              f"{state} after {sc.settle_time_s:.2f} s simulated ({out['wall_time_s']:.2f} s wall)")
        for o in out["objects"]:
            mark = "  <- target" if o["name"] == sc.target else ""
            print(f"  {o['name']}  size {o['size']}  pos {o['pos']}{mark}")
        if rrd is not None:
            print(f"recording: {rrd}")
    return out

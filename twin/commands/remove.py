"""`clutternav remove`: take one object out of a scenario, physically or by deletion."""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from twin import args as types
from twin.sim.scenarios import ALL_SCENARIOS
from twin.skill.removal import MODES


def add_args(p: argparse.ArgumentParser) -> None:
    """Remove one object (grasp-and-lift or delete) and measure the disturbance."""
    p.add_argument("--scenario", required=True, help=f"one of: {', '.join(ALL_SCENARIOS)}")
    p.add_argument("--seed", type=types.seed, default=0)
    p.add_argument("--objects", type=int, default=None)
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--object", type=types.non_empty, help="name of the object to remove (e.g. box_07)")
    which.add_argument("--top", action="store_true", help="the highest object")
    which.add_argument("--target", action="store_true", help="the scenario's target")
    p.add_argument("--mode", choices=MODES, default="physical")
    p.add_argument("--moved-threshold", type=float, default=0.01, help="m; displacement that counts as moved")
    p.add_argument("--json", action="store_true")
    p.add_argument("--rrd", default=None, help="Rerun recording of the whole motion")
    from twin.commands.scene import add_ycb_args
    from twin.commands.skill_args import add_skill_args

    add_ycb_args(p)
    add_skill_args(p)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from twin.commands.scene import ycb_options
    from twin.commands.skill_args import skill_from_args
    from twin.errors import UsageError
    from twin.io import check_writable
    from twin.sim.scenarios import make_scenario
    from twin.skill.rig import Rig

    skill, predict = skill_from_args(args)
    rrd = check_writable(args.rrd, ".rrd", what="--rrd") if args.rrd is not None else None
    if not args.moved_threshold > 0:
        raise UsageError(f"--moved-threshold must be > 0 m, got {args.moved_threshold}")
    rig = Rig.from_scenario(make_scenario(args.scenario, args.seed, args.objects, with_robot=True,
                                          **ycb_options(args)))
    name = args.object or (rig.top_object() if args.top else rig.scenario.target)
    rig.scene.check_object(name)
    t0 = time.perf_counter()
    if rrd is None:
        outcome = rig.remove(name, args.mode, params=skill, moved_threshold=args.moved_threshold, predict=predict)
    else:
        from twin.viz import log_boxes, log_path
        from twin.viz.recording import SceneRecording

        with SceneRecording(rig.scene, rrd, kind="remove") as rec:
            t_start = rig.scene.time
            log_boxes(rec.stream, "twin/truth/removed", rig.scene.true_boxes([name]), color=(230, 40, 40))
            outcome = rig.remove(name, args.mode, params=skill, moved_threshold=args.moved_threshold,
                                 predict=predict)
            done = rig.last_skill
            rec.stream.set_time("sim_time", duration=t_start)
            if done is not None and done.grasp is not None:
                from twin.geometry.box import Box
                from twin.geometry.obb import OBB
                from twin.geometry.transforms import matrix_to_quat

                def as_box(k: int, o: OBB) -> Box:
                    return Box(f"finger_{k}", o.centre, 2 * o.half, matrix_to_quat(o.R))

                log_boxes(rec.stream, "twin/plan/fingers", [as_box(k, o) for k, o in enumerate(done.grasp.fingers)],
                          color=(60, 160, 255))
                log_path(rec.stream, "twin/plan/waypoints", np.array([w[:3] for w in done.tcp_waypoints]))
            paths = [plan.tcp_path for _, plan in rig.arm.executed if len(plan.tcp_path) > 1]
            if paths:
                log_path(rec.stream, "twin/plan/tcp_path", paths, color=(255, 200, 0))
    out = outcome.to_json()
    out["wall_time_s"] = round(time.perf_counter() - t0, 3)
    if rig.last_skill is not None:
        out["skill"] = {"candidates": rig.last_skill.candidates, "tried": rig.last_skill.attempts,
                        "push": rig.last_skill.push}
    if not args.json:
        print(f"{args.mode} removal of {name}: {out['outcome']}; disturbance {out['disturbance_m'] * 100:.2f} cm, "
              f"{out['moved']} moved; {out['sim_time_s']:.2f} s simulated in {out['wall_time_s']:.2f} s")
        if rrd is not None:
            print(f"recording: {rrd}")
    return out

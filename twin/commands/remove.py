"""`clutternav remove`: take one object out of a scenario, physically or by deletion.

One step of the one episode loop (`twin.rl.episode.run_episode` on `twin.rl.env.RemovalEnv`, as
``eval`` and ``demo``): a policy that takes the named object (``--object``, ``--top``, ``--target``),
every object offered (the named one is tried even when no grasp is planned for it).
"""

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
    p.add_argument("--moved-threshold", type=types.float_range(1e-3, 0.5, unit="m"), default=0.01,
                   help="m; displacement that counts as moved (0.001..0.5; below 1 mm settling drift would count)")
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
    from twin.rl.env import RemovalEnv
    from twin.rl.episode import run_episode
    from twin.skill.grasp import top_z

    skill, predict = skill_from_args(args)
    rrd = check_writable(args.rrd, ".rrd", what="--rrd") if args.rrd is not None else None
    if not args.moved_threshold > 0:
        raise UsageError(f"--moved-threshold must be > 0 m, got {args.moved_threshold}")
    if args.scenario not in ALL_SCENARIOS:
        raise UsageError(f"unknown scenario {args.scenario!r}; allowed: {', '.join(ALL_SCENARIOS)}")
    env = RemovalEnv(mode=args.mode, scenarios=(args.scenario,), moved_threshold=args.moved_threshold,
                     scenario_options=ycb_options(args), skill=skill, predict=predict)
    chosen: dict[str, Any] = {}

    def take(obs: Any, feasible: np.ndarray, rng: np.random.Generator) -> int:
        if args.top:
            return int(max(np.flatnonzero(obs.valid), key=lambda i: top_z(obs.boxes[i])))
        slot = obs.target_slot if args.target else obs.slot_of(args.object)
        assert slot is not None  # checked when the episode started
        return int(slot)

    def start(e: RemovalEnv) -> None:
        assert e.scenario is not None
        if args.object is not None:
            e.scenario.scene.check_object(args.object)  # before anything moves
        if rrd is not None:
            from twin.viz import log_boxes
            from twin.viz.recording import SceneRecording

            rec = chosen["rec"] = SceneRecording(e.scenario.scene, rrd, kind="remove").__enter__()
            chosen["t"] = e.scenario.scene.time
            obs = e.last
            assert obs is not None
            box = obs.boxes[take(obs, obs.valid, np.random.default_rng(0))]
            log_boxes(rec.stream, "twin/truth/removed", [box] if box is not None else [], color=(230, 40, 40))

    t0 = time.perf_counter()
    try:
        res = run_episode(env, take, "remove", args.scenario, args.seed, args.objects, max_steps=1,
                          on_start=start, feasibility=False)
        if "rec" in chosen:
            _log_plan(chosen["rec"], env, chosen["t"])
    except BaseException as exc:
        if "rec" in chosen:
            chosen["rec"].__exit__(type(exc), exc, None)
        raise
    finally:
        env.close()
    if "rec" in chosen:
        chosen["rec"].__exit__(None, None, None)
    step = res.steps[0]
    out = dict(step.outcome)
    out["wall_time_s"] = round(time.perf_counter() - t0, 3)
    done = env.last_skill if args.mode == "physical" else None
    if done is not None:
        out["skill"] = {"candidates": done.candidates, "tried": done.attempts, "push": done.push}
    if not args.json:
        print(f"{args.mode} removal of {step.object}: {out['outcome']}; disturbance "
              f"{out['disturbance_m'] * 100:.2f} cm, {out['moved']} moved; {out['sim_time_s']:.2f} s simulated in "
              f"{out['wall_time_s']:.2f} s")
        if rrd is not None:
            print(f"recording: {rrd}")
    return out


def _log_plan(rec: Any, env: Any, t_start: float) -> None:
    """The executed candidate's finger boxes and waypoints, and every TCP path, into the recording."""
    from twin.geometry.box import Box
    from twin.geometry.obb import OBB
    from twin.geometry.transforms import matrix_to_quat
    from twin.viz import log_boxes, log_path

    rec.stream.set_time("sim_time", duration=t_start)
    done = env.last_skill
    if done is not None and done.grasp is not None:
        def as_box(k: int, o: OBB) -> Box:
            return Box(f"finger_{k}", o.centre, 2 * o.half, matrix_to_quat(o.R))

        log_boxes(rec.stream, "twin/plan/fingers", [as_box(k, o) for k, o in enumerate(done.grasp.fingers)],
                  color=(60, 160, 255))
        log_path(rec.stream, "twin/plan/waypoints", np.array([w[:3] for w in done.tcp_waypoints]))
    if env.rig is not None:
        paths = [plan.tcp_path for _, plan in env.rig.arm.executed if len(plan.tcp_path) > 1]
        if paths:
            log_path(rec.stream, "twin/plan/tcp_path", paths, color=(255, 200, 0))

"""`clutternav demo`: one physical ClutterNav episode on a pyramid, perception on, in Rerun.

The twin builds a seeded pyramid, the overhead camera's depth goes through the perception
pipeline, the shipped critic and the planner choose, the UR5e + 3F remove objects until the
target is out. ``--policy`` is the exposure variant by default (``clutternav_exposure``, the
best planner of the physical headline) or the paper's planner (``clutternav``). The recording
(``runs/demo.rrd``) holds the robot's motion, the point cloud coloured by segment, the fitted
boxes, and per step the decision view: boxes coloured by the combined score S, target and choice
marked, the bar charts of the influence (|G| for the paper's planner, the exposure E for the
variant), removability Q and S (the paper's Figs. 7–9; `clutternav figures runs/demo.rrd --out
DIR` draws them as PNG).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

DEMO_POLICIES = ("clutternav_exposure", "clutternav")  # planners with a decision view


def add_args(p: argparse.ArgumentParser) -> None:
    """One physical ClutterNav episode with perception, recorded in Rerun."""
    p.add_argument("--scenario", default="pyramid")
    from twin import args as types

    p.add_argument("--seed", type=types.seed, default=3)
    p.add_argument("--rrd", default="runs/demo.rrd")
    p.add_argument("--max-steps", type=types.int_range(1, 1000), default=20, help="removal cap (a short demo: 1-2)")
    p.add_argument("--source", choices=("perception", "truth"), default="perception")
    p.add_argument("--weights", default=None, help="critic file (default: the shipped physical critic)")
    p.add_argument("--policy", choices=DEMO_POLICIES, default=DEMO_POLICIES[0],
                   help="the exposure variant (default) or the paper's planner")
    p.add_argument("--spawn", action="store_true", help="open the Rerun viewer on the recording")
    p.add_argument("--dataset", default=None, help="also write the episode as a LeRobot v3 dataset (a new folder)")
    p.add_argument("--json", action="store_true")


def _log_decision(stream: Any, env: Any, slot: int, decision: dict[str, Any], step: int) -> None:
    """The decision view of this step (`twin.viz.log_decision`); the slot names go into the
    step record too, so ``--json`` output gives `clutternav figures` the same labels."""
    from twin.viz import DecisionStep, log_decision

    obs = env.last
    decision["names"] = [b.name if b is not None else None for b in obs.boxes]
    if not decision.get("q"):
        return
    ds = DecisionStep.from_record(step, {"decision": decision, "slot": slot, "target_slot": obs.target_slot},
                                  time_s=env.scenario.scene.time)
    log_decision(stream, ds, [obs.boxes[k] for k in ds.slots])


def _log_observation(stream: Any, env: Any) -> None:
    import numpy as np

    from twin.viz import log_boxes, log_depth, log_points

    obs = env.last
    boxes = [b for b in obs.boxes if b is not None]
    log_boxes(stream, "perception/boxes", boxes, color=(255, 140, 0), labels=False)
    truth = env.world.truth() or {}  # drawn next to the detections: display, not the robot side
    log_boxes(stream, "perception/truth", list(truth.values()), color=(90, 200, 90), labels=False)
    result, frame = env.observer.last_perception, env.observer.last_frame
    if result is not None and frame is not None:
        pts = result.points.reshape(-1, 3)
        lab = result.object_labels.reshape(-1)
        ok = np.isfinite(pts).all(axis=1) & (lab >= 0)
        if ok.any():
            log_points(stream, "perception/points", pts[ok], labels=lab[ok])
        log_depth(stream, "perception/camera", frame.depth, frame.camera)


def _capture(args: argparse.Namespace) -> Any:
    """The episode's capture for ``--dataset`` (its folder checked before the episode runs)."""
    if not args.dataset:
        return None
    from twin.dataset.capture import EpisodeCapture
    from twin.io import check_out_dir

    check_out_dir(args.dataset, what="--dataset", new=True)
    return EpisodeCapture("twin", meta={"policy": args.policy})


def run(args: argparse.Namespace) -> dict[str, Any]:
    from policies.registry import make_policy
    from policies.weights import load_critic, shipped_weights
    from twin.errors import UsageError
    from twin.io import output_file
    from twin.rl.env import RemovalEnv
    from twin.rl.episode import run_episode
    from twin.sim.scenarios import SCENARIOS
    from twin.viz import log_scalar
    from twin.viz.recording import SceneRecording

    if args.scenario not in SCENARIOS:
        raise UsageError(f"unknown scenario {args.scenario!r}; allowed: {', '.join(SCENARIOS)}")
    if args.max_steps < 1:
        raise UsageError(f"--max-steps must be >= 1, got {args.max_steps}")
    rrd = output_file(args.rrd, ".rrd", what="--rrd")  # its folder created (runs/ on a fresh checkout)
    capture = _capture(args)
    weights = args.weights or shipped_weights("physical")
    critic, _ = load_critic(weights)
    env = RemovalEnv(mode="physical", source=args.source)
    policy = make_policy(args.policy, critic, env)
    rec: dict[str, Any] = {}
    t0 = time.perf_counter()

    def on_start(e: Any) -> None:
        if capture is not None:
            capture.on_start(e)
        rec["r"] = SceneRecording(e.scenario.scene, rrd, kind="demo").__enter__()
        rec["r"].set_time()
        _log_observation(rec["r"].stream, e)

    def before_step(e: Any, slot: int, decision: dict[str, Any]) -> None:
        r = rec["r"]
        r.set_time()
        _log_decision(r.stream, e, slot, decision, len(res_steps))
        if capture is not None:
            capture.before_step(e, slot, decision)

    def on_step(e: Any, step: Any) -> None:
        r = rec["r"]
        r.set_time()
        if capture is not None:
            capture.on_step(e, step)
        log_scalar(r.stream, "metrics/disturbance_m", float(step.outcome["disturbance_m"]))
        log_scalar(r.stream, "metrics/moved", float(step.outcome["moved"]))
        _log_observation(r.stream, e)
        if not args.json:
            o = step.outcome
            print(f"  step {len(res_steps) + 1}: {step.object} -> {o['outcome']}, disturbance "
                  f"{o['disturbance_m'] * 100:.1f} cm, {o['moved']} moved")
        res_steps.append(step)

    res_steps: list[Any] = []
    if not args.json:
        print(f"demo: {args.scenario} seed {args.seed}, {args.policy}, physical removals, {args.source} boxes, "
              f"critic {weights}")
    try:
        res = run_episode(env, policy, args.policy, args.scenario, args.seed, max_steps=args.max_steps,
                          seed=args.seed, on_step=on_step, decision_info=policy.info, on_start=on_start,
                          before_step=before_step)
    except BaseException as exc:
        if "r" in rec:
            rec["r"].__exit__(type(exc), exc, None)
        raise
    rec["r"].__exit__(None, None, None)
    dataset = None
    if capture is not None:
        from twin.dataset.writer import write_dataset

        dataset = write_dataset([capture.finish(env, res)], Path(args.dataset))
    env.close()
    wall = time.perf_counter() - t0
    out = {"scenario": args.scenario, "seed": args.seed, "policy": args.policy, "target": res.target,
           "target_reached": res.success,
           "removals": res.removals, "attempts": res.attempts, "failures": res.failures,
           "disturbance_m": res.disturbance_m, "moved": res.moved, "sim_time_s": res.sim_time_s,
           "wall_time_s": wall, "rrd": str(rrd), "steps": res.to_json(with_steps=True)["steps"]}
    if dataset is not None:
        out["dataset"] = dataset
    if not args.json:
        state = "reached" if res.success else "NOT reached"
        print(f"target {res.target} {state} after {res.removals} removals ({res.attempts} attempts); "
              f"disturbance {res.disturbance_m * 100:.1f} cm, {res.moved} objects moved; "
              f"{res.sim_time_s:.0f} s simulated in {wall:.0f} s")
        print(f"recording: {rrd}  (view: rerun {rrd})")
        if dataset is not None:
            print(f"dataset: {args.dataset} ({dataset['frames']} frames, {dataset['bytes'] / 1e6:.2f} MB)")
    if args.spawn:
        import shutil
        import subprocess

        viewer = shutil.which("rerun")
        if viewer:
            subprocess.Popen([viewer, str(rrd)])
        elif not args.json:
            print("no Rerun viewer on PATH; open the file with `rerun runs/demo.rrd` on a machine with a display")
    return out

"""`clutternav perceive`: one overhead depth frame of a scenario → boxes, scored against the truth.

Renders the ``overhead`` camera (depth; optional RealSense-like noise, seeded by ``--seed``),
runs `twin.perception.perceive` and `twin.rl.features.build_state`, and scores the detections
against the scenario's true boxes that the camera sees (segmentation render, evaluation only).
The target is found by colour in the RGB image (`twin.perception.target`, ``--target-colour``,
default black) and checked against the scenario's target. ``--rrd`` records the scene, the depth
image with its pinhole, the object points coloured by segment, and the detected boxes next to
the true ones; ``--rgb`` adds the colour image under the same pinhole. ``--pipeline legacy``
runs the first, hand-written pipeline (for comparison).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from twin import args as types
from twin.sim.scenarios import ALL_SCENARIOS


def add_args(p: argparse.ArgumentParser) -> None:
    """Perceive a scenario from the overhead depth camera and score the boxes."""
    p.add_argument("--scenario", required=True, help=f"one of: {', '.join(ALL_SCENARIOS)}")
    p.add_argument("--seed", type=types.seed, default=0, help="scenario seed (also seeds the noise)")
    p.add_argument("--objects", type=int, default=None, help="object count (scenario default)")
    p.add_argument("--noise", action="store_true",
                   help="RealSense-like depth noise, with the settings for noisy depth")
    p.add_argument("--stride", type=types.int_range(1, 32), default=None,
                   help="use every N-th pixel, 1..32 (default 2; 1 with --noise)")
    p.add_argument("--with-robot", action="store_true",
                   help="keep the arm in the scene (its links in view may be detected)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--rrd", default=None, help="write a Rerun recording of the frame and boxes")
    p.add_argument("--rgb", action="store_true", help="record the colour image too (with --rrd)")
    p.add_argument("--target-colour", default="black",
                   help="colour of the target: black, white or R,G,B in 0..255 (default black)")
    p.add_argument("--pipeline", choices=("open3d", "legacy"), default="open3d",
                   help="perception pipeline (legacy: the first, hand-written one)")
    from twin.commands.scene import add_ycb_args

    add_ycb_args(p)


def _box_json(box: Any) -> dict[str, Any]:
    return {"name": box.name, "pos": [round(float(v), 5) for v in box.pos],
            "size": [round(float(v), 5) for v in box.size], "yaw": round(float(box.yaw), 5),
            "quat": [round(float(v), 6) for v in box.quat]}


def run(args: argparse.Namespace) -> dict[str, Any]:
    import mujoco

    from twin.errors import UsageError
    from twin.io import check_writable
    from twin.perception import PerceptionParams, perceive
    from twin.perception.camera import CameraModel, DepthNoise, render
    from twin.perception.evaluate import evaluate, visibility
    from twin.rl.features import build_state
    from twin.sim.physics import TABLE_TOP_Z
    from twin.sim.scenarios import make_scenario

    rrd = check_writable(args.rrd, ".rrd", what="--rrd") if args.rrd is not None else None
    if args.stride is not None and args.stride < 1:
        raise UsageError(f"--stride must be an integer >= 1, got {args.stride}")
    if args.rgb and rrd is None:
        raise UsageError("--rgb records the colour image into the recording: give --rrd too")
    from twin.perception.cloud import warm_up
    from twin.perception.target import TargetColour, find_target

    colour = TargetColour.parse(args.target_colour)
    kw = {} if args.stride is None else {"stride": args.stride}
    if args.pipeline == "legacy":
        params = PerceptionParams.legacy(bool(args.noise), **kw)
    else:
        params = PerceptionParams.for_noisy_depth(**kw) if args.noise else PerceptionParams(**kw)
    from twin.commands.scene import ycb_options

    sc = make_scenario(args.scenario, args.seed, args.objects, with_robot=args.with_robot, **ycb_options(args))
    scene = sc.scene
    camera = CameraModel.from_mujoco(scene.model, scene.data, "overhead")
    renderer = mujoco.Renderer(scene.model, camera.height, camera.width)
    try:
        render(renderer, scene.data, camera)  # warm-up: the first render uploads the model
        warm_up()  # and the first open3d call imports it
        t0 = time.perf_counter()
        frame = render(renderer, scene.data, camera, noise=DepthNoise() if args.noise else None,
                       rng=np.random.default_rng(args.seed))
        t1 = time.perf_counter()
        result = perceive(frame.depth, camera, params)
        t2 = time.perf_counter()
        build_state(result.boxes, params.table_z)
        t3 = time.perf_counter()
        truth_frame = render(renderer, scene.data, camera, rgb=True, segmentation=True)
    finally:
        renderer.close()
    assert truth_frame.segmentation is not None
    truth = scene.true_boxes()
    vis = visibility(truth, truth_frame.segmentation, truth_frame.body_names, truth_frame.depth,
                     camera)
    ev = evaluate(result.boxes, truth, vis)
    assert truth_frame.rgb is not None  # the colour image is aligned to the depth (same pinhole)
    k, score = find_target(truth_frame.rgb, result, colour)
    found = result.boxes[k].name if k is not None else None
    matched = {d: t for d, t, _, _ in ev.matches}
    timings = {"render": t1 - t0, **result.timings, "features": t3 - t2, "total": t3 - t0}
    out: dict[str, Any] = {
        "scenario": sc.name, "seed": sc.seed, "objects": len(truth), "noise": bool(args.noise),
        "stride": params.stride, "table_z": TABLE_TOP_Z,
        "detections": [_box_json(b) for b in result.boxes],
        "metrics": ev.metrics(),
        "matches": [{"detection": d, "object": t, "centroid_error_m": round(c, 5),
                     "size_error_m": round(s, 5)} for d, t, c, s in ev.matches],
        "target": {"object": sc.target, "detection": found, "score": round(score, 3),
                   "correct": found is not None and matched.get(found) == sc.target,
                   "top_visible": round(vis.get(sc.target, (0, 0.0))[1], 3),
                   "colour": list(colour.rgb)},
        "pipeline": params.backend, "pixel_step": result.pixel_step,
        "timings_ms": {k: round(v * 1e3, 2) for k, v in timings.items()},
        "wall_time_s": round(t3 - t0, 4),
    }
    if rrd is not None:
        _record(rrd, sc, frame, result, [t for t in truth if vis[t.name][0] > 0],
                truth_frame.rgb if args.rgb else None)
    if not args.json:
        m = out["metrics"]

        def mm(v: float | None) -> str:
            return "n/a" if v is None else f"{v * 1e3:.1f} mm"

        print(f"{sc.name} seed {sc.seed}: {len(result.boxes)} detections of {m['n_visible']} "
              f"visible objects ({len(truth)} in the scene), noise {'on' if args.noise else 'off'}"
              f", stride {params.stride} ({out['pixel_step']}-pixel grid, {args.pipeline})")
        print(f"  recall {m['recall']:.2f} (of {m['n_eligible']} with >= 30 % of the top visible)"
              f", precision {m['precision']:.2f}, centroid error {mm(m['centroid_error_median_m'])}"
              f", size error {mm(m['size_error_median_m'])} (medians)")
        tg = out["target"]
        print(f"  target {sc.target}: by colour {tg['detection'] or 'not found'} "
              f"({'correct' if tg['correct'] else 'wrong' if tg['detection'] else '-'}, score "
              f"{tg['score']:.2f}, top {tg['top_visible']:.0%} visible)")
        print("  " + ", ".join(f"{k} {v:.1f} ms" for k, v in out["timings_ms"].items()))
        if rrd is not None:
            print(f"recording: {rrd}")
    return out


def _record(path: Any, sc: Any, frame: Any, result: Any, visible_truth: list[Any],
            rgb: Any = None) -> None:
    from twin.viz import log_boxes, log_depth, log_points
    from twin.viz.recording import SceneRecording

    with SceneRecording(sc.scene, path, kind="perceive") as rec:
        rec.set_time()
        log_depth(rec.stream, "perception/camera", frame.depth, frame.camera)
        if rgb is not None:  # same pinhole as the depth image
            import rerun as rr

            rec.stream.log("perception/camera/image/rgb", rr.Image(rgb))
        pts = result.points.reshape(-1, 3)
        ok = np.all(np.isfinite(pts), axis=1)
        log_points(rec.stream, "perception/points", pts[ok],
                   labels=result.object_labels.reshape(-1)[ok].astype(np.int64))
        log_boxes(rec.stream, "perception/detections", result.boxes, color=(255, 160, 0))
        log_boxes(rec.stream, "perception/truth", visible_truth, color=(90, 200, 90))

"""Latency and accuracy of render → boxes → features on 640×480 overhead frames, per scenario,
the open3d pipeline and the first (legacy, hand-written) one side by side in one run.

    python benchmarks/bench_perception.py [--scenarios clutter pyramid stack wall]
        [--seeds 0 1 2] [--noise off|on|both] [--pipelines open3d legacy] [--repeats 10]
        [--stride 2] [--json]

For every pipeline × scenario × seed × noise setting: the median, p90 and p95 of each stage over
``repeats`` runs after one warm-up — depth render (+ noise), point cloud (+ denoise, crop, table
removal, outliers), normals, region growing, box fitting, features, total — then the target by
colour (`twin.perception.target` on the RGB render; timed apart: ``target_ms``, the RGB render
itself is not counted) and the frame's recall / precision / median centroid and size errors
against the truth (objects with ≥ 30 % of the top face visible count for recall). A summary per
pipeline × noise pools every frame's totals. Run with ``MUJOCO_GL=egl`` and ``taskset -c 0``
for the one-core figure (issue 14: ≤ 30 ms with noise on, goal ≤ 15 ms).
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np

from twin.perception import PerceptionParams, perceive
from twin.perception.camera import DepthNoise, render
from twin.perception.cloud import warm_up
from twin.perception.evaluate import evaluate, visibility
from twin.perception.target import find_target
from twin.rl.features import build_state
from twin.sim.scenarios import make_scenario
from twin.stdout import print_record

STAGES = ("render", "cloud", "normals", "segment", "boxes", "features", "total")
# CPU time of this process per frame (all its threads): on a machine whose other cores are busy
# it still tells the work a frame costs, where the wall times above measure the queue as well.
CPU = ("cpu_total", "cpu_perception")


def params_for(pipeline: str, noise: bool, stride: int) -> PerceptionParams:
    if pipeline == "legacy":
        return PerceptionParams.legacy(noise) if noise else PerceptionParams.legacy(stride=stride)
    return PerceptionParams.for_noisy_depth() if noise else PerceptionParams(stride=stride)


def bench_one(name: str, seed: int, noise: bool, repeats: int, stride: int,
              pipeline: str = "open3d") -> dict[str, Any]:
    sc = make_scenario(name, seed, with_robot=False)
    scene = sc.scene
    renderer = mujoco.Renderer(scene.model, 480, 640)
    params = params_for(pipeline, noise, stride)
    depth_noise = DepthNoise() if noise else None
    rng = np.random.default_rng(seed)
    times: dict[str, list[float]] = {s: [] for s in (*STAGES, *CPU)}
    result = None
    for _ in range(repeats + 1):  # the first run warms up caches and the GL context
        c0, t0 = time.process_time(), time.perf_counter()
        frame = render(renderer, scene.data, noise=depth_noise, rng=rng)
        c1, t1 = time.process_time(), time.perf_counter()
        result = perceive(frame.depth, frame.camera, params)
        t2 = time.perf_counter()
        build_state(result.boxes, params.table_z)
        c3, t3 = time.process_time(), time.perf_counter()
        for k, v in {"render": t1 - t0, **result.timings, "features": t3 - t2,
                     "total": t3 - t0, "cpu_total": c3 - c0, "cpu_perception": c3 - c1}.items():
            times[k].append(v)
    truth_frame = render(renderer, scene.data, rgb=True, segmentation=True)
    renderer.close()
    assert result is not None and truth_frame.segmentation is not None
    assert truth_frame.rgb is not None
    t0 = time.perf_counter()
    k, _ = find_target(truth_frame.rgb, result)
    target_ms = (time.perf_counter() - t0) * 1e3
    truth = scene.true_boxes()
    vis = visibility(truth, truth_frame.segmentation, truth_frame.body_names,
                     truth_frame.depth, truth_frame.camera)
    ev = evaluate(result.boxes, truth, vis)
    found = result.boxes[k].name if k is not None else None
    correct = found is not None and {d: t for d, t, _, _ in ev.matches}.get(found) == sc.target
    stages = {k: {"median_ms": float(np.median(v[1:]) * 1e3),
                  "p90_ms": float(np.percentile(v[1:], 90) * 1e3),
                  "p95_ms": float(np.percentile(v[1:], 95) * 1e3)} for k, v in times.items()}
    return {"pipeline": pipeline, "scenario": name, "seed": seed, "noise": noise,
            "pixel_step": result.pixel_step, "objects": len(truth),
            "detections": len(result.boxes), "repeats": repeats, "stages": stages,
            "totals_ms": [v * 1e3 for v in times["total"][1:]], "metrics": ev.metrics(),
            "target": {"found": found, "correct": correct, "ms": target_ms,
                       "top_visible": vis[sc.target][1]}}


def _mm(v: float | None) -> str:
    return "   n/a" if v is None else f"{v * 1e3:6.1f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=["clutter", "pyramid", "stack", "wall"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--pipelines", nargs="+", choices=("open3d", "legacy"),
                    default=["open3d", "legacy"])
    ap.add_argument("--noise", choices=("off", "on", "both"), default="both")
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--stride", type=int, default=PerceptionParams().stride,
                    help="stride with noise off (noise on uses its own settings)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    noises = {"off": [False], "on": [True], "both": [False, True]}[args.noise]
    warm_up()
    rows = [bench_one(n, s, z, args.repeats, args.stride, pl) for z in noises
            for n in args.scenarios for s in args.seeds for pl in args.pipelines]
    summary = []
    for pl in args.pipelines:
        for z in noises:
            tot = [t for r in rows if r["pipeline"] == pl and r["noise"] == z
                   for t in r["totals_ms"]]
            cpu = {k: [r["stages"][k]["median_ms"] for r in rows if r["pipeline"] == pl and r["noise"] == z]
                   for k in CPU}
            summary.append({"pipeline": pl, "noise": z, "frames": len(tot),
                            "total_median_ms": float(np.median(tot)),
                            "total_p95_ms": float(np.percentile(tot, 95)),
                            **{f"{k}_median_ms": float(np.median(v)) for k, v in cpu.items()}})
    if args.json:
        print_record({"rows": rows, "summary": summary}, indent=2)
        return
    print("pipeline scenario seed noise step  det/obj  recall  prec  centroid  size (mm, medians)"
          " target | " + "  ".join(f"{s:>8s}" for s in STAGES) + "  (median ms)")
    for r in rows:
        m = r["metrics"]
        tg = "ok" if r["target"]["correct"] else ("-" if r["target"]["found"] is None else "WRONG")
        print(f"{r['pipeline']:8s} {r['scenario']:8s} {r['seed']:4d} "
              f"{'on' if r['noise'] else 'off':>5s} "
              f"{r['pixel_step']:4d}  {r['detections']:3d}/{r['objects']:<3d}  {m['recall']:6.2f} "
              f"{m['precision']:5.2f}  {_mm(m['centroid_error_median_m'])}  "
              f"{_mm(m['size_error_median_m'])}             {tg:>6s} | "
              + "  ".join(f"{r['stages'][s]['median_ms']:8.1f}" for s in STAGES))
    for s_ in summary:
        print(f"{s_['pipeline']:8s} noise {'on ' if s_['noise'] else 'off'}: total median "
              f"{s_['total_median_ms']:.1f} ms, p95 {s_['total_p95_ms']:.1f} ms "
              f"over {s_['frames']} frames; CPU per frame {s_['cpu_total_median_ms']:.1f} ms "
              f"(perception alone {s_['cpu_perception_median_ms']:.1f} ms)")


if __name__ == "__main__":
    main()

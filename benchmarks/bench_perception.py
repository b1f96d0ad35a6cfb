"""Latency and accuracy of render → boxes → features on 640×480 overhead frames, per scenario.

    python benchmarks/bench_perception.py [--scenarios clutter pyramid stack wall]
        [--seeds 0 1] [--noise off|on|both] [--repeats 10] [--stride 2] [--json]

For every scenario × seed × noise setting: the median (and p90) of each stage over ``repeats``
runs after one warm-up — depth render, point cloud (+ crop and table removal), normals, region
growing, box fitting, features, total — and the frame's recall / precision / median centroid
and size errors against the truth (objects with ≥ 30 % of the top face visible count for
recall). The issue's latency target: clutter (30 boxes), noise off, median total ≤ 100 ms on
one core. Run with ``MUJOCO_GL=egl`` and ``taskset -c 0`` for the one-core figure.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np

from twin.camera import DepthNoise, render
from twin.features import build_state
from twin.perception import PerceptionParams, perceive
from twin.perception.evaluate import evaluate, visibility
from twin.scenarios import make_scenario

STAGES = ("render", "cloud", "normals", "segment", "boxes", "features", "total")


def bench_one(name: str, seed: int, noise: bool, repeats: int, stride: int) -> dict[str, Any]:
    scene = make_scenario(name, seed, with_robot=False).scene
    renderer = mujoco.Renderer(scene.model, 480, 640)
    params = PerceptionParams.for_noisy_depth() if noise else PerceptionParams(stride=stride)
    depth_noise = DepthNoise() if noise else None
    rng = np.random.default_rng(seed)
    times: dict[str, list[float]] = {s: [] for s in STAGES}
    result = None
    for _ in range(repeats + 1):  # the first run warms up caches and the GL context
        t0 = time.perf_counter()
        frame = render(renderer, scene.data, noise=depth_noise, rng=rng)
        t1 = time.perf_counter()
        result = perceive(frame.depth, frame.camera, params)
        t2 = time.perf_counter()
        build_state(result.boxes, params.table_z)
        t3 = time.perf_counter()
        for k, v in {"render": t1 - t0, **result.timings, "features": t3 - t2,
                     "total": t3 - t0}.items():
            times[k].append(v)
    truth_frame = render(renderer, scene.data, segmentation=True)
    renderer.close()
    assert result is not None and truth_frame.segmentation is not None
    truth = scene.true_boxes()
    vis = visibility(truth, truth_frame.segmentation, truth_frame.body_names,
                     truth_frame.depth, truth_frame.camera)
    metrics = evaluate(result.boxes, truth, vis).metrics()
    stages = {k: {"median_ms": float(np.median(v[1:]) * 1e3),
                  "p90_ms": float(np.percentile(v[1:], 90) * 1e3)} for k, v in times.items()}
    return {"scenario": name, "seed": seed, "noise": noise, "stride": params.stride,
            "objects": len(truth), "detections": len(result.boxes), "repeats": repeats,
            "stages": stages, "metrics": metrics}


def _mm(v: float | None) -> str:
    return "   n/a" if v is None else f"{v * 1e3:6.1f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=["clutter", "pyramid", "stack", "wall"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    ap.add_argument("--noise", choices=("off", "on", "both"), default="both")
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--stride", type=int, default=PerceptionParams().stride,
                    help="stride with noise off (noise on uses its own settings)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    noises = {"off": [False], "on": [True], "both": [False, True]}[args.noise]
    rows = [bench_one(n, s, z, args.repeats, args.stride)
            for z in noises for n in args.scenarios for s in args.seeds]
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print("scenario seed noise stride  det/obj  recall  prec  centroid  size (mm, medians) | "
          + "  ".join(f"{s:>8s}" for s in STAGES) + "  (median ms)")
    for r in rows:
        m = r["metrics"]
        print(f"{r['scenario']:8s} {r['seed']:4d} {'on' if r['noise'] else 'off':>5s} "
              f"{r['stride']:6d}  {r['detections']:3d}/{r['objects']:<3d}  {m['recall']:6.2f} "
              f"{m['precision']:5.2f}  {_mm(m['centroid_error_median_m'])}  "
              f"{_mm(m['size_error_median_m'])}             | "
              + "  ".join(f"{r['stages'][s]['median_ms']:8.1f}" for s in STAGES))


if __name__ == "__main__":
    main()

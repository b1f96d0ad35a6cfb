"""The top object of fresh piles, removed physically: how often it comes out, and why not.

For every seed of a range, the scenario (default: the 30-cuboid clutter) is built and settled,
and its highest object is removed by the physical skill (`twin.skill.rig.Rig.remove_top`, ground-truth
boxes). Prints successes, failure reasons, the tilt of the object (degrees from level) and of
the approach used, disturbance and wall time per seed, and the totals; ``--json`` for scripts.
For a removal that ended ``infeasible`` (no pinch, and no push or tip made one), ``push_refusals``
counts why the push planner refused each candidate (`twin.skill.push.plan_push`'s ``refusals``),
judged on the pile as it stood before the removal.

Usage: ``python benchmarks/bench_top_object.py [--scenario clutter] [--seeds 0-19] [--predict K]
[--objects N] [--ycb-dir DIR] [--json]`` (``--scenario ycb --objects 12``: the top of a 12-object
YCB pile; the YCB folder defaults to ``$CLUTTERNAV_YCB_DIR`` or ../shared/ycb beside the project)
(the slow test `tests/test_dense_grasp.py` asks for 19 of seeds 0–19; 7001–7020 are seeds the
project never tuned on).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections import Counter
from pathlib import Path

import numpy as np

from twin.errors import UsageError
from twin.geometry.transforms import quat_to_matrix
from twin.sim.scenarios import DATA_SCENARIOS, layout, make_scenario
from twin.sim.ycb import ENV_DIR
from twin.skill.predict import PredictParams
from twin.skill.push import PushParams, plan_push
from twin.skill.rig import Rig
from twin.stdout import print_record


def seed_range(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    try:
        a, b = int(lo), int(hi or lo)
    except ValueError:
        raise UsageError(f"--seeds must be A-B or A (integers), got {text!r}") from None
    if not 0 <= a <= b or b - a > 999:
        raise UsageError(f"--seeds must satisfy 0 <= A <= B, at most 1000 seeds, got {text!r}")
    return list(range(a, b + 1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="clutter")
    ap.add_argument("--seeds", default="0-19")
    ap.add_argument("--predict", type=int, default=0)
    ap.add_argument("--objects", type=int, default=None, help="objects in the pile (default: the scenario's)")
    ap.add_argument("--ycb-dir", default=os.environ.get(ENV_DIR) or str(Path(__file__).resolve().parents[1]
                                                                         / "../shared/ycb"))
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    opts = {"ycb_dir": args.ycb_dir} if args.scenario in DATA_SCENARIOS else {}
    try:
        seeds = seed_range(args.seeds)
        predict = PredictParams(candidates=args.predict) if args.predict else None
        layout(args.scenario, seeds[0], args.objects, **opts)  # a bad scenario, count or folder: stop now
    except UsageError as exc:
        ap.exit(2, f"bench_top_object: error: {exc}\n")
    rows = []
    for seed in seeds:
        rig = Rig.from_scenario(make_scenario(args.scenario, seed, args.objects, with_robot=True, **opts))
        name = rig.top_object()
        R = quat_to_matrix(rig.scene.quat(name))
        tilt = float(np.degrees(np.arccos(min(1.0, float(np.max(np.abs(R[2, :])))))))
        before = rig.scene.true_boxes()
        t = time.perf_counter()
        out = rig.remove(name, "physical", predict=predict)
        g = rig.last_skill.grasp if rig.last_skill else None
        rows.append({"seed": seed, "object": name, "object_tilt_deg": round(tilt, 1), "outcome": out.outcome,
                     "moved_far": out.moved_far,
                     "approach_tilt_deg": round(float(np.degrees(g.tilt)), 1) if g else None,
                     "attempts": out.attempts, "disturbance_m": round(out.disturbance_m, 4),
                     "wall_s": round(time.perf_counter() - t, 2)})
        if out.outcome == "infeasible":
            refusals: Counter[str] = Counter()
            box = next(b for b in before if b.name == name)
            plan_push(box, [b for b in before if b.name != name], PushParams(), refusals=refusals)
            rows[-1]["push_refusals"] = dict(sorted(refusals.items()))
        if not args.json:
            print(f"seed {seed}: {name} tilted {tilt:4.1f}° -> {out.outcome}"
                  f" (approach {rows[-1]['approach_tilt_deg']}°, D {out.disturbance_m * 100:.2f} cm)", flush=True)
    ok = sum(r["outcome"] == "success" for r in rows)
    refused: Counter[str] = Counter()
    for r in rows:
        refused.update(r.get("push_refusals", {}))
    summary = {"scenario": args.scenario, "objects": args.objects, "seeds": args.seeds, "successes": ok,
               "trials": len(rows),
               "outcomes": dict(Counter(r["outcome"] for r in rows)),
               "push_refusals_when_infeasible": dict(sorted(refused.items())),
               "median_wall_s": statistics.median(r["wall_s"] for r in rows), "runs": rows}
    if args.json:
        print_record(summary, indent=1)
    else:
        print(f"{ok} of {len(rows)} removed; outcomes {summary['outcomes']}; median wall {summary['median_wall_s']} s")


if __name__ == "__main__":
    main()

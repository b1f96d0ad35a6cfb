"""Does sleeping change what a removal measures? Same scenes, same removals, sleep on vs off.

For each scenario and seed, every k-th object is deleted from a snapshot of the settled scene
(``twin.skill.removal.remove_delete``, which keeps the pile awake for the first 0.3 s) with MuJoCo's
sleeping enabled and disabled; prints the disturbance D and moved count O_d of both, their
agreement, and the wall time of each. Usage: ``python benchmarks/bench_sleep.py [--json]``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from twin.sim.scenarios import make_scenario
from twin.skill.removal import remove_delete
from twin.stdout import print_record


def compare(name: str, seed: int, every: int) -> list[dict]:
    rows = []
    scenes = {s: make_scenario(name, seed, with_robot=False, sleep=s) for s in (True, False)}
    victims = scenes[True].scene.present[::every]
    for v in victims:
        rec = {"scenario": name, "seed": seed, "object": v}
        for s, sc in scenes.items():
            snap = sc.scene.snapshot()
            t = time.perf_counter()
            out = remove_delete(sc.scene, v)
            rec[f"{'sleep' if s else 'awake'}"] = (out.disturbance_m, out.moved, time.perf_counter() - t)
            sc.scene.restore(snap)
        rows.append(rec)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--every", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    rows = [r for name in ("clutter", "pyramid", "stack", "wall") for seed in range(a.seeds)
            for r in compare(name, seed, a.every)]
    ds, da = np.array([r["sleep"][0] for r in rows]), np.array([r["awake"][0] for r in rows])
    ms, ma = np.array([r["sleep"][1] for r in rows]), np.array([r["awake"][1] for r in rows])
    summary = {
        "removals": len(rows),
        "D_mean_sleep_m": float(ds.mean()), "D_mean_awake_m": float(da.mean()),
        "D_median_abs_diff_m": float(np.median(np.abs(ds - da))),
        "D_pearson": float(np.corrcoef(ds, da)[0, 1]),
        "moved_equal_share": float(np.mean(ms == ma)),
        "wall_median_sleep_s": statistics.median(r["sleep"][2] for r in rows),
        "wall_median_awake_s": statistics.median(r["awake"][2] for r in rows),
    }
    if a.json:
        print_record({"summary": summary, "rows": rows}, indent=1)
    else:
        for k, v in summary.items():
            print(f"{k:24s} {v:.4f}" if isinstance(v, float) else f"{k:24s} {v}")


if __name__ == "__main__":
    main()

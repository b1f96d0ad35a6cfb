"""Label removal against the full physical removal: agreement and speed-up, on the same states.

For every scenario and seed the scene is built and settled; for every graspable object of that
first state both removals run from the same snapshot — the episode's full removal
(`twin.rl.env.RemovalEnv.remove_slot`: rise, transit, descent, pinch, 0.2 m lift, carry, drop)
and the label removal (`twin.skill.label_removal`: pre-grasp start, lift until clear, no carry).
Prints per scenario the share of objects where success and O_d agree, the mean absolute
difference of D_total and its Pearson correlation, and CPU seconds per removal of each (one
process; ``taskset -c 1`` for one core), the ratio being the speed-up; ``--json`` for scripts.

Usage: ``python benchmarks/bench_labels.py [--scenarios clutter,pyramid,...] [--seeds 30000-30002] [--json]``
(seeds 30000+ are used by no label set, validation or table).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from twin.errors import UsageError
from twin.rl.env import RemovalEnv
from twin.rl.episode import feasible_slots
from twin.skill.label_removal import label_removal
from twin.stdout import print_record

SCENARIOS = "clutter,pyramid,stack,wall,hw_surface,hw_occluded,hw_perimeter"


def seed_range(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    try:
        a, b = int(lo), int(hi or lo)
    except ValueError:
        raise UsageError(f"--seeds must be A-B or A (integers), got {text!r}") from None
    if not 0 <= a <= b or b - a > 999:
        raise UsageError(f"--seeds must satisfy 0 <= A <= B, at most 1000 seeds, got {text!r}")
    return list(range(a, b + 1))


def measure(env: RemovalEnv, scenario: str, seed: int) -> list[dict[str, float]]:
    env.reset(seed=0, options={"scenario": scenario, "scenario_seed": seed})
    obs, snap = env.last, env.snapshot()
    assert obs is not None and env.scenario is not None and env.rig is not None
    rows = []
    for slot in np.flatnonzero(feasible_slots(obs)):
        t = time.process_time()
        full = env.remove_slot(int(slot))
        cpu_full = time.process_time() - t
        env.restore(snap)
        t = time.process_time()
        lab = label_removal(env.scenario.scene, env.rig.arm, env.rig.gripper, str(obs.names[slot]))
        cpu_label = time.process_time() - t
        env.restore(snap)
        rows.append({"success_agree": float(full.success == lab.success), "moved_agree": float(full.moved == lab.moved),
                     "d_full": full.disturbance_m, "d_label": lab.disturbance_m, "cpu_full": cpu_full,
                     "cpu_label": cpu_label, "sim_full": full.sim_time_s, "sim_label": lab.sim_time_s})
    return rows


def summary(rows: list[dict[str, float]]) -> dict[str, float]:
    a = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    spread = len(rows) > 2 and a["d_full"].std() > 0
    corr = float(np.corrcoef(a["d_full"], a["d_label"])[0, 1]) if spread else float("nan")
    return {"objects": len(rows), "success_agree": float(a["success_agree"].mean()),
            "moved_agree": float(a["moved_agree"].mean()),
            "d_mae_mm": float(1000 * np.abs(a["d_full"] - a["d_label"]).mean()), "d_corr": corr,
            "cpu_full_s": float(a["cpu_full"].mean()), "cpu_label_s": float(a["cpu_label"].mean()),
            "speedup": float(a["cpu_full"].mean() / a["cpu_label"].mean()),
            "sim_full_s": float(a["sim_full"].mean()), "sim_label_s": float(a["sim_label"].mean())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default=SCENARIOS)
    ap.add_argument("--seeds", default="30000-30002")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    try:
        seeds = seed_range(args.seeds)
        env = RemovalEnv(mode="physical", features="extended", scenarios=tuple(args.scenarios.split(",")))
    except UsageError as exc:
        ap.exit(2, f"bench_labels: error: {exc}\n")
    out: dict[str, dict[str, float]] = {}
    every: list[dict[str, float]] = []
    for s in args.scenarios.split(","):
        rows = [r for seed in seeds for r in measure(env, s, seed)]
        if rows:
            out[s], every = summary(rows), every + rows
    out["all"] = summary(every)
    if args.json:
        print_record(out, indent=2)
        return
    print(f"{'scenario':<14}{'objects':>8}{'success':>9}{'O_d':>7}{'D mae mm':>10}{'D corr':>8}"
          f"{'full s':>8}{'label s':>9}{'speed-up':>10}")
    for s, r in out.items():
        print(f"{s:<14}{r['objects']:>8}{100 * r['success_agree']:>8.0f}%{100 * r['moved_agree']:>6.0f}%"
              f"{r['d_mae_mm']:>10.2f}{r['d_corr']:>8.2f}{r['cpu_full_s']:>8.3f}{r['cpu_label_s']:>9.3f}"
              f"{r['speedup']:>9.1f}x")
    print("CPU seconds per removal in this process (one core); agreement on the same snapshot")


if __name__ == "__main__":
    main()

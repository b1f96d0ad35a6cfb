"""Decision latency of the ClutterNav planner (and of one batched critic query) on one core.

    python benchmarks/bench_planner.py [--objects 30] [--repeats 300] [--weights FILE] [--arch mlp|set] [--json]

Without ``--weights`` a randomly initialised critic of the default size is timed (``--arch
mlp``: two hidden layers of 256, n_max 40, F 10; ``--arch set``: the set critic's defaults, F 18,
with the exposure head and goal features); the latency does not depend on the weights' values.
Timed: the paper's decision (``plan``: Q and the integrated gradients), and for a set critic with
an exposure head the exposure variant (``plan_exposure`` with the goal features computed from
the boxes, as `policies.baselines.ExposurePolicy` does). Aim: median decision <= 5 ms for 30
objects on one core.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from policies.critic import Critic
from policies.planner import plan, plan_exposure
from policies.set_critic import SetCritic
from policies.weights import load_critic
from twin.geometry.box import Box
from twin.rl.goal import GOAL_NAMES, goal_features
from twin.stdout import print_record


def percentiles(samples_s: list[float]) -> dict[str, float]:
    ms = np.asarray(samples_s) * 1e3
    return {"median_ms": float(np.median(ms)), "p90_ms": float(np.percentile(ms, 90)),
            "min_ms": float(ms.min())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", type=int, default=30)
    ap.add_argument("--repeats", type=int, default=300)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--weights", default=None, help="a critic .pt file (default: random critic)")
    ap.add_argument("--arch", choices=("mlp", "set"), default="mlp", help="the random critic's architecture")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    if args.weights:
        critic, _ = load_critic(args.weights)
    else:
        torch.manual_seed(0)
        critic = (Critic(40, 10, (256, 256)) if args.arch == "mlp"
                  else SetCritic(40, 18, goal_dim=len(GOAL_NAMES))).eval()
    n_max, f = critic.n_max, critic.n_features
    rng = np.random.default_rng(0)
    obs = np.zeros((n_max, f + 1), np.float32)
    obs[: args.objects, :f] = rng.uniform(0, 1, (args.objects, f))
    obs[: args.objects, -1] = 1.0
    pos = np.zeros((n_max, 3))
    pos[: args.objects] = rng.uniform([0.35, -0.15, 0.0], [0.65, 0.15, 0.25], (args.objects, 3))

    boxes = [Box(f"b{k}", pos[k], np.full(3, 0.08)) if k < args.objects else None for k in range(n_max)]
    exposure = getattr(critic, "x_head", None) is not None
    s = torch.as_tensor(obs)
    plan_t, query_t, expo_t = [], [], []
    for r in range(args.repeats + 20):
        t0 = time.perf_counter()
        with torch.no_grad():
            critic.q_all(s)
        t1 = time.perf_counter()
        plan(critic, obs, 0, pos, rng=r)
        t2 = time.perf_counter()
        if exposure:
            goal = goal_features(boxes, 0) if getattr(critic, "goal_dim", 0) else None
            plan_exposure(critic, obs, 0, pos, goal=goal)
        t3 = time.perf_counter()
        if r >= 20:  # warm-up
            query_t.append(t1 - t0)
            plan_t.append(t2 - t1)
            expo_t.append(t3 - t2)
    result = {
        "objects": args.objects, "n_max": n_max, "n_features": f, "arch": critic.arch, "config": critic.config(),
        "threads": args.threads, "repeats": args.repeats, "parameters": sum(p.numel() for p in critic.parameters()),
        "planner": percentiles(plan_t), "q_all": percentiles(query_t), "aim_ms": 5.0,
        **({"exposure_planner": percentiles(expo_t)} if exposure else {}),
    }
    if args.json:
        print_record(result, indent=2)
        return
    p, q = result["planner"], result["q_all"]
    print(f"{critic.arch} critic {n_max}x{f + 1} {result['config']}, {result['parameters']} parameters, "
          f"{args.threads} thread(s), {args.objects} objects, {args.repeats} repeats")
    print(f"planner decision: median {p['median_ms']:.2f} ms, p90 {p['p90_ms']:.2f} ms "
          f"(aim <= 5 ms)")
    if exposure:
        e = result["exposure_planner"]
        print(f"exposure variant: median {e['median_ms']:.2f} ms, p90 {e['p90_ms']:.2f} ms (goal features included)")
    print(f"q_all query:      median {q['median_ms']:.3f} ms, p90 {q['p90_ms']:.3f} ms")


if __name__ == "__main__":
    main()

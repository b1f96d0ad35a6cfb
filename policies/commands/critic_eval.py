"""`clutternav critic-eval`: rank correlation between the critic and the measured removal cost."""

from __future__ import annotations

import argparse
from typing import Any


def add_args(p: argparse.ArgumentParser) -> None:
    """Validate a critic against true removal costs on held-out scenes."""
    p.add_argument("--mode", choices=("delete", "physical"), default="delete", help="how the true cost is measured")
    p.add_argument("--weights", default=None, help="critic file (default: the shipped critic of --mode)")
    p.add_argument("--scenarios", default="clutter,pyramid,stack,wall")
    p.add_argument("--seeds", default="500-504", help="held-out scene seeds: 'a-b' or 'a,b,c'")
    p.add_argument("--json", action="store_true")


def parse_seeds(text: str) -> list[int]:
    from twin.errors import UsageError

    try:
        if "-" in text:
            a, b = (int(x) for x in text.split("-", 1))
            return list(range(a, b + 1))
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise UsageError(f"--seeds must look like '500-504' or '1,2,3', got {text!r}") from None


def run(args: argparse.Namespace) -> dict[str, Any]:
    from tqdm import tqdm

    from policies.validation import summarise, validate_scene
    from policies.weights import load_critic, shipped_weights
    from twin.env import RemovalEnv
    from twin.errors import UsageError
    from twin.scenarios import SCENARIOS

    scenarios = [s.strip() for s in args.scenarios.split(",") if s.strip()]
    for s in scenarios:
        if s not in SCENARIOS:
            raise UsageError(f"unknown scenario {s!r}; allowed: {', '.join(SCENARIOS)}")
    seeds = parse_seeds(args.seeds)
    if not seeds:
        raise UsageError("give at least one seed")
    path = args.weights or str(shipped_weights(args.mode))
    critic, meta = load_critic(path)
    env = RemovalEnv(mode=args.mode, features=critic.feature_set)  # the columns this critic reads
    scenes = [
        validate_scene(critic, env, s, k)
        for s, k in tqdm([(s, k) for s in scenarios for k in seeds], desc="critic-eval", disable=args.json)
    ]
    rows = summarise(scenes)
    if not args.json:
        print(f"critic {path} (trained in {meta.removal_mode} mode) judged on {args.mode} removals")
        print("| scenario | scenes | objects | Spearman (mean / min) | best in true top 3 |")
        print("|---|---|---|---|---|")
        for r in rows:
            print(
                f"| {r['scenario']} | {r['scenes']} | {r['objects_scored']} | {r['spearman_mean']:.2f} / "
                f"{r['spearman_min']:.2f} | {r['best_in_top3']:.0%} |"
            )
    return {
        "weights": path,
        "trained_mode": meta.removal_mode,
        "judged_mode": args.mode,
        "results": rows,
        "scenes": [s.__dict__ for s in scenes],
    }

"""`clutternav labels`: dense removal labels from the twin (every graspable object of every
visited state, removed from a snapshot), written as a sharded dataset; ``--inspect DIR`` summarises one."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any


def add_args(p: argparse.ArgumentParser) -> None:
    """Generate dense physical-removal labels on the twin (or --inspect a label folder)."""
    from twin import args as types
    from twin.sim.scenarios import SCENARIOS

    p.add_argument("--scenarios", type=types.name_list(SCENARIOS, what="scenario"),
                   default="clutter,pyramid,stack,wall,hw_surface,hw_occluded,hw_perimeter")
    p.add_argument("--scenes", type=types.int_range(1, 100000), default=20, help="scenes per scenario")
    p.add_argument("--depth", type=types.int_range(1, 40), default=8,
                   help="states labelled per scene at most (after 0..depth-1 removals)")
    p.add_argument("--behaviours", type=types.name_list(what="policy"), default="random,geometric,clutternav",
                   help="policies that choose the removal between labelled states (scene k uses the k-th, cycling)")
    p.add_argument("--seed", type=types.seed, default=20000, help="scene seed of scene 0 (eval and validation "
                   "tables use other seeds)")
    p.add_argument("--weights", default=None, help="critic of critic-reading behaviours (default: the shipped one)")
    p.add_argument("--contact-force", type=types.float_range(0.0, 60.0, lo_open=True, unit="N"), default=15.0)
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--address", default=None, help="HOST:PORT of a running Ray cluster (--backend ray)")
    p.add_argument("--workers", type=types.int_range(1, 1024), default=1)
    p.add_argument("--out", default=None, help="label folder (resumed when it holds the same configuration)")
    p.add_argument("--inspect", default=None, metavar="DIR", help="only summarise the labels in DIR")
    p.add_argument("--json", action="store_true")


def run(args: argparse.Namespace) -> dict[str, Any]:
    from policies.label_job import LabelConfig, run_labels
    from policies.registry import POLICIES
    from policies.weights import code_commit
    from twin.args import SEED_MAX
    from twin.errors import UsageError
    from twin.io import check_file, check_out_dir

    if args.inspect:
        return inspect(Path(args.inspect), args.json)
    if not args.out:
        raise UsageError("--out is required (or --inspect DIR)")
    allowed = [p for p in POLICIES if p != "oracle"]
    for b in args.behaviours:
        if b not in allowed:
            raise UsageError(f"unknown behaviour policy {b!r}; allowed: {', '.join(allowed)}")
    if args.seed + args.scenes - 1 > SEED_MAX:
        raise UsageError(f"--seed {args.seed} + --scenes {args.scenes} runs past the last seed {SEED_MAX}")
    cores = os.cpu_count() or 1
    if args.backend == "local" and args.workers > cores:
        raise UsageError(f"--workers must be within 1..{cores} (the cores of this machine), got {args.workers}")
    if args.address and args.backend != "ray":
        raise UsageError("--address needs --backend ray")
    if args.weights:
        check_file(args.weights, "critic weights")
    from policies.registry import READS_CRITIC

    if any(b in READS_CRITIC for b in args.behaviours):
        from policies.weights import load_critic, shipped_weights

        load_critic(args.weights or shipped_weights("physical"))
    check_out_dir(args.out)
    if args.backend == "ray":
        from policies.ray_cluster import check_reachable, import_ray

        import_ray()
        if args.address:
            check_reachable(args.address, 10.0)
    from policies.backends import make_backend

    cfg = LabelConfig(tuple(args.scenarios), args.scenes, args.depth, tuple(args.behaviours), args.seed,
                      args.weights, args.contact_force)
    stats = run_labels(cfg, Path(args.out), make_backend(args.backend, args.workers, args.address),
                       progress=not args.json, code_commit=code_commit())
    if stats["labels"]:
        stats["cpu_s_per_label"] = round(stats["cpu_s"] / stats["labels"], 4)
        stats["wall_s_per_label"] = round(stats["wall_s"] / stats["labels"], 4)
    if not args.json:
        print(f"{stats['written']} scenes labelled ({stats['resumed']} already in {args.out}), "
              f"{stats['labels']} labels in {stats['states']} states"
              + (f", {stats['cpu_s_per_label']:.3f} s CPU per label" if stats["labels"] else ""))
        for e in stats["errors"]:
            print(f"  failed: {e.get('key', '?')}: {e['error']}")
    return stats


def inspect(root: Path, as_json: bool) -> dict[str, Any]:
    """Per scenario: scenes, states, labels, success, mean O_d and D_total, share that uncovers the target."""
    import json

    from twin.rl.label_store import check_manifest, read_labels

    m = check_manifest(root)
    ls = read_labels([root], "paper")
    out: dict[str, Any] = {"folder": str(root), "config": m["config"], "code_commit": m["code_commit"],
                           "shards": len(ls.files), "scenarios": {}}
    walls = []
    for side in sorted((root / "shards").glob("*.json")):
        meta = json.loads(side.read_text())
        if meta.get("labels"):
            walls.append((float(meta.get("cpu_s", 0.0)), int(meta["labels"])))
    for s in sorted(set(ls.scenario.tolist())):
        k = ls.scenario == s
        lab = ls.labelled[k]
        moved = -ls.reward[k][lab & ls.success[k]]
        out["scenarios"][s] = {
            "scenes": len(set(ls.scene[k].tolist())), "states": int(k.sum()), "labels": int(lab.sum()),
            "success_rate": float(ls.success[k][lab].mean()) if lab.any() else None,
            "mean_cost": float(moved.mean()) if moved.size else None,
            "uncovers_target": float((ls.progress[k][lab] > 0).mean()) if lab.any() else None}
    if walls:
        out["cpu_s_per_label"] = round(sum(w for w, _ in walls) / max(sum(n for _, n in walls), 1), 4)
    if not as_json:
        print(f"{root}: {out['shards']} scenes, {int(ls.labelled.sum())} labels, code {out['code_commit'][:12]}")
        print(f"{'scenario':<14}{'scenes':>7}{'states':>8}{'labels':>8}{'success':>9}{'cost':>8}{'uncovers':>10}")
        for s, r in out["scenarios"].items():
            print(f"{s:<14}{r['scenes']:>7}{r['states']:>8}{r['labels']:>8}"
                  f"{_pct(r['success_rate']):>9}{_num(r['mean_cost']):>8}{_pct(r['uncovers_target']):>10}")
        if "cpu_s_per_label" in out:
            print(f"{out['cpu_s_per_label']:.3f} s CPU per label")
    return out


def _pct(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.0f}%"


def _num(x: float | None) -> str:
    return "–" if x is None else f"{x:.3f}"

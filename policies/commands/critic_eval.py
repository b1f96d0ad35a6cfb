"""`clutternav critic-eval`: rank correlation between the critic and the measured removal cost."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def add_args(p: argparse.ArgumentParser) -> None:
    """Validate a critic against true removal costs on held-out scenes."""
    p.add_argument("--mode", choices=("delete", "physical"), default="delete", help="how the true cost is measured")
    p.add_argument("--weights", type=_weights_list, default=None,
                   help="critic file, or several comma-separated (judged on the same true costs, measured once); "
                        "default: the shipped critic of --mode")
    from twin import args as types
    from twin.sim.scenarios import SCENARIOS

    p.add_argument("--scenarios", type=types.name_list(SCENARIOS, "scenario"), default="clutter,pyramid,stack,wall")
    p.add_argument("--seeds", type=_seed_text, default="500-504",
                   help=f"held-out scene seeds: 'a-b' or 'a,b,c' (0..{types.SEED_MAX}, at most {types.MAX_SEEDS})")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="also write <critic>_<mode>.json and .md into DIR (e.g. results/critic)")
    p.add_argument("--labels", type=types.name_list(what="label folder"), default=None, metavar="DIR[,DIR]",
                   help="judge on dense labels (clutternav labels) instead of measuring removals: Spearman "
                        "against the labelled costs and the target term's hit rate (policies.target_term)")
    p.add_argument("--table", default=None, metavar="DIR",
                   help="only print the table of every validation file in DIR (as in docs/results/critic.md)")
    p.add_argument("--json", action="store_true")


def _weights_list(text: str) -> list[str]:
    """``--weights FILE[,FILE...]`` checked while parsing: no empty entry."""
    items = [w.strip() for w in text.split(",")]
    if not all(items):
        raise argparse.ArgumentTypeError(f"{text!r}: give FILE or FILE,FILE,... without empty entries")
    return items


def _seed_text(text: str) -> str:
    """``--seeds`` checked while parsing, kept as written (it is recorded in the results)."""
    from twin.args import seed_list

    seed_list(text)
    return text


def parse_seeds(text: str) -> list[int]:
    import argparse

    from twin.args import seed_list
    from twin.errors import UsageError

    try:
        return seed_list(text)
    except argparse.ArgumentTypeError as exc:
        raise UsageError(f"--seeds {exc}") from None


def run(args: argparse.Namespace) -> dict[str, Any]:
    from tqdm import tqdm

    from policies.validation import summarise, validate_critics
    from policies.validation_file import FORMAT as VALIDATION_FORMAT
    from policies.weights import load_critic, shipped_weights
    from twin.errors import UsageError
    from twin.io import check_dir, check_out_dir
    from twin.rl.env import RemovalEnv
    from twin.sim.scenarios import SCENARIOS

    if args.table:
        return table(check_dir(args.table, "--table"), args.json)
    out_dir = Path(args.out) if args.out else None
    if out_dir is not None:
        check_out_dir(out_dir)  # created when the results are written
    scenarios = list(args.scenarios)
    for s in scenarios:
        if s not in SCENARIOS:
            raise UsageError(f"unknown scenario {s!r}; allowed: {', '.join(SCENARIOS)}")
    seeds = parse_seeds(args.seeds)
    if not seeds:
        raise UsageError("give at least one seed")
    paths = args.weights or [str(shipped_weights(args.mode))]
    if len(set(Path(w).stem for w in paths)) < len(paths):
        raise UsageError(f"--weights names two critics of one file name: {', '.join(paths)}")
    loaded = [load_critic(w) for w in paths]  # every file checked before any scene is measured
    for w, (critic, meta) in zip(paths, loaded, strict=True):
        if critic.feature_set is None:
            raise UsageError(f"critic {w} reads columns of no known feature set: {list(meta.feature_names)[:4]}…")
    if args.labels:
        return _on_labels(args, paths, loaded, out_dir)
    critics = [c for c, _ in loaded]
    env = RemovalEnv(mode=args.mode, features=str(critics[0].feature_set))  # others rebuild their columns
    per_scene = [
        validate_critics(critics, env, s, k)
        for s, k in tqdm([(s, k) for s in scenarios for k in seeds], desc="critic-eval", disable=args.json)
    ]
    results = []
    for i, (path, (critic, meta)) in enumerate(zip(paths, loaded, strict=True)):
        scenes = [v[i] for v in per_scene]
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
        results.append({
            "format": VALIDATION_FORMAT,
            "weights": path,
            "features": critic.feature_set,
            "trained_mode": meta.removal_mode,
            "trained_steps": meta.steps,
            "judged_mode": args.mode,
            "seeds": args.seeds,
            "results": rows,
            "scenes": [s.__dict__ for s in scenes],
        })
    if out_dir is not None:
        from twin.io import atomic_files, atomic_path, write_json

        with atomic_files(out_dir) as stage:  # every critic's .json + .md as one set (a full disk: none)
            for result in results:
                name = f"{Path(result['weights']).stem}_{args.mode}"
                write_json(stage / f"{name}.json", result)
                with atomic_path(stage / f"{name}.md") as tmp:
                    tmp.write_text(markdown([result]))
        if not args.json:
            print("written: " + ", ".join(f"{out_dir / Path(r['weights']).stem}_{args.mode}.{ext}"
                                          for r in results for ext in ("json", "md")))
    return results[0] if len(results) == 1 else {"critics": results}


def _on_labels(args: argparse.Namespace, paths: list[str], loaded: list[Any], out_dir: Path | None) -> dict[str, Any]:
    """``--labels``: every critic on the label folders' states (none of them should have trained on
    these scenes: give a validation label set)."""
    from policies.label_train import ranking
    from policies.target_term import hit_rates
    from twin.io import check_dir, write_json
    from twin.rl.label_store import read_labels

    roots = [check_dir(d, "--labels") for d in args.labels]
    results = []
    for path, (critic, meta) in zip(paths, loaded, strict=True):
        ls = read_labels(roots, str(critic.feature_set))
        rho, hits = ranking(critic, ls), hit_rates(ls, critic)
        results.append({"weights": path, "features": critic.feature_set, "arch": meta.arch,
                        "judged_on": [str(r) for r in roots], "states": len(ls), "spearman": rho, "target_term": hits})
        if not args.json:
            print(f"critic {path} ({meta.arch}, {critic.feature_set}) on {len(ls)} labelled states")
            print("| scenario | ρ all | ρ graspable | hits: paper | influence | exposure | geometric | chance |")
            print("|---|---|---|---|---|---|---|---|")
            for s in sorted(set(rho) | set(hits)):
                r, h = rho.get(s, {}), hits.get(s, {})
                print(f"| {s} | {_rho(r.get('all'))} | {_rho(r.get('graspable'))} | " + " | ".join(
                    _pct(h.get(k)) for k in ("paper", "influence", "exposure", "geometric", "chance")) + " |")
    if out_dir is not None:
        from twin.io import atomic_files

        with atomic_files(out_dir) as stage:  # one set: a full disk leaves the earlier files whole
            for res in results:
                write_json(stage / f"{Path(res['weights']).stem}_labels.json", res)
    return results[0] if len(results) == 1 else {"critics": results}


def _pct(v: float | None) -> str:
    return "–" if v is None or v != v else f"{100 * v:.0f}%"


def _rho(v: float | None) -> str:
    """ρ to two decimals; "–" where it is undefined (every true cost tied)."""
    return "–" if v is None or v != v else f"{v:.2f}"


def markdown(results: list[dict[str, Any]]) -> str:
    """The validation table: a row per (critic, judged mode), Spearman ρ / ρ with 1 cm ties / share of
    scenes whose best object is among the three truly cheapest, per scenario."""
    scen = sorted({r["scenario"] for res in results for r in res["results"]},
                  key=lambda s: (s.startswith("hw_"), s))
    lines = ["| critic | features | judged on | " + " | ".join(scen) + " |", "|---" * (len(scen) + 3) + "|"]
    for res in results:
        by = {r["scenario"]: r for r in res["results"]}
        cells = []
        for s in scen:
            r = by.get(s)
            cells.append("–" if r is None else f"{_rho(r['spearman_mean'])} / {_rho(r['spearman_ties_mean'])} / "
                         f"{r['best_in_top3']:.0%}")
        lines.append(f"| `{Path(res['weights']).name}` | {res.get('features', 'paper')} | {res['judged_mode']} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def table(folder: Path, as_json: bool) -> dict[str, Any]:
    from policies.validation_file import read_validation
    from twin.errors import UsageError

    files = sorted(f for f in folder.glob("*.json") if not f.name.endswith("_labels.json"))  # --labels: another format
    if not files:
        raise UsageError(f"{folder} holds no critic validation (*.json from critic-eval --out)")
    results = [read_validation(f) for f in files]
    text = markdown(results)
    if not as_json:
        print(text)
    return {"table": text, "files": [str(f) for f in files]}

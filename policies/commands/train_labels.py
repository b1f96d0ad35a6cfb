"""`clutternav train --from-labels DIR[,DIR...] --arch mlp|set`: supervised critic training on
dense labels (`policies.label_train`), the weights written with the data's hashes and the curve."""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path
from typing import Any

# Defaults of the options shared with --from-dataset (which has its own: `policies.dataset_train.FinetuneConfig`).
LABEL_DEFAULTS: dict[str, Any] = {"arch": "set", "epochs": 60, "lr": 1e-3, "batch": 64, "val_share": 0.15}


def add_label_args(p: argparse.ArgumentParser) -> None:
    from twin import args as types

    g = p.add_argument_group("training on dense labels (--from-labels); --epochs, --lr, --batch, --val-share and "
                             "--threads also serve --from-dataset, with its own defaults")
    g.add_argument("--from-labels", type=types.name_list(what="label folder"), default=None, metavar="DIR[,DIR]",
                   help="train supervised on these label folders (clutternav labels) instead of SAC")
    g.add_argument("--arch", type=types.choice(("mlp", "set"), "architecture"), default=None,
                   help="mlp: the paper's three-layer MLP; set: the set critic (self-attention over objects; the "
                        "default); --from-dataset keeps the start critic's")
    g.add_argument("--epochs", type=types.int_range(1, 10000), default=None,
                   help="default 60 (--from-labels), 30 (--from-dataset)")
    g.add_argument("--lr", type=types.float_range(0.0, 1.0, lo_open=True), default=None,
                   help="default 1e-3 (--from-labels), 3e-4 (--from-dataset)")
    g.add_argument("--batch", type=types.int_range(1, 100000), default=None,
                   help="states (--from-labels, default 64) or removals (--from-dataset, default 32) per batch")
    g.add_argument("--val-share", type=types.float_range(0.0, 0.9, lo_open=True, hi_open=True), default=None,
                   help="held out for validation: a share of each scenario's scenes (--from-labels, default 0.15) "
                        "or of the episodes (--from-dataset, default 0.2)")
    g.add_argument("--rank-weight", type=types.float_range(0.0, 100.0), default=0.5)
    g.add_argument("--exposure-weight", type=types.float_range(0.0, 100.0), default=0.5)
    g.add_argument("--d-model", type=types.int_range(4, 1024), default=64, help="set critic: token width")
    g.add_argument("--layers", type=types.int_range(1, 16), default=2, help="set critic: attention blocks")
    g.add_argument("--heads", type=types.int_range(1, 64), default=4, help="set critic: attention heads")
    g.add_argument("--no-exposure", action="store_true", help="set critic: without the exposure head")
    g.add_argument("--dropout", type=types.float_range(0.0, 1.0, hi_open=True), default=0.1,
                   help="set critic: dropout inside the attention blocks while training")
    g.add_argument("--weight-decay", type=types.float_range(0.0, 1.0), default=1e-3)
    g.add_argument("--no-goal", action="store_true",
                   help="set critic: an exposure head without the goal features (twin.rl.goal)")
    g.add_argument("--threads", type=types.int_range(1, 256), default=1, help="torch threads (default 1)")


def _digest(files: list[str]) -> str:
    h = hashlib.sha256()
    for f in sorted(files):
        h.update(Path(f).name.encode())
        h.update(Path(f).read_bytes())
    return h.hexdigest()


def run_from_labels(args: argparse.Namespace, out: Path, command: str) -> dict[str, Any]:
    from policies.label_train import TrainConfig, ranking, train
    from policies.weights import CriticMeta, code_commit, save_critic
    from twin.errors import UsageError
    from twin.io import check_dir, check_writable, write_json
    from twin.rl.features import FEATURE_SETS
    from twin.rl.goal import GOAL_NAMES
    from twin.rl.label_store import read_labels

    if args.d_model % args.heads:
        raise UsageError(f"--d-model {args.d_model} must be divisible by --heads {args.heads}")
    if args.init_critic or args.resume:
        raise UsageError("--init-critic and --resume belong to SAC training; --from-labels trains from scratch")
    roots = [check_dir(d, "--from-labels") for d in args.from_labels]
    curve_path = out.with_suffix(".curve.csv")
    check_writable(curve_path, ".csv", what="--out")
    if args.plot:
        check_writable(args.plot, ".png", what="--plot")
    ls = read_labels(roots, args.features)  # every shard checked before the first step
    import torch

    torch.set_num_threads(args.threads)  # small networks: one thread beats contended ones
    cfg = TrainConfig(arch=args.arch, epochs=args.epochs, batch=args.batch, lr=args.lr, val_share=args.val_share,
                      rank_weight=args.rank_weight, exposure_weight=args.exposure_weight, seed=args.seed,
                      weight_decay=args.weight_decay,
                      set_config={"d_model": args.d_model, "heads": args.heads, "layers": args.layers,
                                  "ff": 2 * args.d_model, "exposure": not args.no_exposure,
                                  "goal_dim": 0 if args.no_goal or args.no_exposure else len(GOAL_NAMES),
                                  "dropout": args.dropout})
    from tqdm import tqdm

    bar = tqdm(total=cfg.epochs, desc=f"train {cfg.arch}", unit="epoch", disable=args.json)

    def tick(epoch: int, row: dict[str, float]) -> None:
        bar.update(1)
        bar.set_postfix(train=f"{row['train_loss']:.4f}", val=f"{row['val_loss']:.4f}")

    try:
        model, curve, facts = train(ls, cfg, tick)
    finally:
        bar.close()
    model.feature_set = args.features
    val = ls.subset(_val_mask(ls, facts))
    val_rho = ranking(model, val)
    from policies.target_term import hit_rates

    val_hits = hit_rates(val, model)["all"] if len(val) else {}
    labels_sha = _digest(ls.files)
    meta = CriticMeta(n_max=model.n_max, n_features=model.n_features, feature_names=FEATURE_SETS[args.features],
                      command=command, seed=args.seed, removal_mode="physical", gamma=0.0, steps=cfg.epochs,
                      arch=cfg.arch, arch_config=model.config() if cfg.arch == "set" else {},
                      hidden=tuple(cfg.hidden) if cfg.arch == "mlp" else (256, 256),  # type: ignore[arg-type]
                      extra={"trained_on": "dense labels", "label_folders": [str(r) for r in roots],
                             "labels_sha256": labels_sha, "label_states": len(ls),
                             "labels": int(ls.labelled.sum()), "code_commit": code_commit(),
                             "val_spearman": val_rho, "val_target_term": val_hits,
                             "parameters": sum(p.numel() for p in model.parameters()),
                             **{k: v for k, v in facts.items() if k != "val_scenes"},
                             "loss": {k: getattr(cfg, k) for k in ("huber", "rank_weight", "rank_tau", "tie",
                                                                   "exposure_weight", "failure_penalty")}})
    _write_curve(curve_path, curve)  # the companions first, the weights last (the run's completion mark)
    write_json(out.with_suffix(".val.json"), {"val_scenes": facts["val_scenes"], "val_spearman": val_rho,
                                              "val_target_term": val_hits})
    if args.plot:
        from policies.plots import plot_label_training

        plot_label_training(curve, Path(args.plot), f"{cfg.arch} critic on dense labels")
    path = save_critic(out, model, meta)
    result: dict[str, Any] = {"weights": str(path), "arch": cfg.arch, "states": len(ls),
                              "labels": int(ls.labelled.sum()), "best_epoch": facts["best_epoch"],
                              "best_val_loss": facts["best_val_loss"], "wall_time_s": facts["wall_time_s"],
                              "val_spearman": val_rho, "val_target_term": val_hits, "curve": str(curve_path)}
    if args.plot:
        result["plot"] = str(args.plot)
    if not args.json:
        print(f"{cfg.arch} critic written to {path}: {len(ls)} states, {int(ls.labelled.sum())} labels, best val "
              f"loss {facts['best_val_loss']:.4f} at epoch {facts['best_epoch']} ({facts['wall_time_s']:.0f} s)")
        def num(x: float | None) -> str:
            return "–" if x is None else f"{x:.2f}"

        print("held-out Spearman (all / graspable): " + ", ".join(
            f"{s} {num(r['all'])}/{num(r['graspable'])}" for s, r in val_rho.items()))
    return result


def _val_mask(ls: Any, facts: dict[str, Any]) -> Any:
    import numpy as np

    names = set(facts["val_scenes"])
    return np.array([ls.files[int(s)].rsplit("/", 1)[-1] in names for s in ls.scene])


def _write_curve(path: Path, curve: list[dict[str, float]]) -> None:
    from twin.io import atomic_path

    keys = sorted({k for row in curve for k in row}, key=lambda k: (k != "epoch", k))
    lines = [",".join(keys)] + [",".join(json.dumps(row.get(k, "")) for k in keys) for row in curve]
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")

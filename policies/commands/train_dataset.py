"""`clutternav train --from-dataset DIR[,DIR...]`: fine-tune a critic on the physical removals
logged in LeRobot datasets of an emulated or real cell (`policies.dataset_train`), starting from
``--init-critic`` (default: the shipped physical critic), held-out episodes for validation."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def add_dataset_args(p: argparse.ArgumentParser) -> None:
    from twin import args as types

    g = p.add_argument_group("fine-tuning on logged removals (--from-dataset)")
    g.add_argument("--from-dataset", type=types.name_list(what="dataset folder"), default=None, metavar="DIR[,DIR]",
                   help="fine-tune --init-critic (default: the shipped physical critic) on the removals these "
                        "datasets logged on an emulated or real cell")
    g.add_argument("--anchor", type=types.float_range(0.0, 1000.0), default=1.0,
                   help="weight of the pull towards the start critic's Q on the objects not tried (default 1)")


def run_from_dataset(args: argparse.Namespace, out: Path, command: str) -> dict[str, Any]:
    from policies.dataset_train import FinetuneConfig, finetune, logged_removals, spearman_logged, split_episodes
    from policies.weights import CriticMeta, code_commit, load_critic, save_critic, shipped_weights
    from twin.dataset.reader import open_dataset, read_episodes
    from twin.errors import UsageError
    from twin.io import check_file, write_json

    if args.from_labels or args.resume or args.steps is not None or args.algo != "sac":
        raise UsageError("--from-dataset fine-tunes on logged removals: --from-labels, --resume, --steps and "
                         "--algo her do not apply")
    start_path = check_file(args.init_critic, "--init-critic") if args.init_critic else shipped_weights("physical")
    start, start_meta = load_critic(start_path)
    feature_set = getattr(start, "feature_set", None) or "paper"
    if args.features is not None and args.features != feature_set:
        raise UsageError(f"--features {args.features}: fine-tuning keeps the start critic's feature set "
                         f"({feature_set}); drop --features or start from a critic of that set (--init-critic)")
    if args.arch is not None:
        raise UsageError("--arch: fine-tuning keeps the start critic's architecture; drop --arch")
    opened = [open_dataset(d, "--from-dataset") for d in args.from_dataset]  # every folder checked first
    episodes = [e for ds in opened for e in read_episodes(ds)]
    data = logged_removals(episodes, feature_set)
    if data.obs.shape[1:] != (start.n_max, start.n_features + 1):
        raise UsageError(f"the datasets' {feature_set!r} observations are {data.obs.shape[1:]}, the critic reads "
                         f"({start.n_max}, {start.n_features + 1})")
    given = {k: getattr(args, k) for k in ("epochs", "batch", "lr", "val_share") if getattr(args, k) is not None}
    cfg = FinetuneConfig(**given, anchor=args.anchor, seed=args.seed)  # FinetuneConfig's defaults for the rest
    import torch

    torch.set_num_threads(args.threads)
    model, curve, facts = finetune(start, data, cfg)
    _, va = split_episodes(data, cfg.val_share, cfg.seed)
    rho = {"start": spearman_logged(start, _subset(data, va)), "tuned": spearman_logged(model, _subset(data, va))}
    meta = CriticMeta(**{**start_meta.to_json(), "hidden": tuple(start_meta.hidden),
                         "feature_names": tuple(start_meta.feature_names), "command": command, "seed": args.seed,
                         "steps": cfg.epochs,
                         # its own record; the start critic's (what it was trained on, how) nested under "start"
                         "extra": {"start": {"file": str(start_path), "command": start_meta.command,
                                             "steps": start_meta.steps, "extra": start_meta.extra},
                                   "fine_tuned_from": str(start_path),
                                   "trained_on": "logged physical removals",
                                   "datasets": [str(d) for d in args.from_dataset], "removals": len(data),
                                   "episodes": len(episodes), "code_commit": code_commit(),
                                   "val_spearman_logged": rho, **facts,
                                   "finetune": {k: getattr(cfg, k) for k in ("lr", "anchor", "huber", "epochs",
                                                                             "val_share", "failure_penalty")}}})
    model.feature_set = feature_set
    write_json(out.with_suffix(".curve.json"), curve)
    path = save_critic(out, model, meta)
    result = {"weights": str(path), "start": str(start_path), "removals": len(data), "episodes": len(episodes),
              **facts, "val_spearman_logged": rho, "curve": str(out.with_suffix(".curve.json"))}
    if not args.json:
        print(f"critic fine-tuned on {len(data)} logged removals of {len(set(data.episode.tolist()))} cell episodes "
              f"({len(episodes)} read) -> {path}: held-out "
              f"Huber {facts['start_val_huber']:.4f} -> {facts['best_val_huber']:.4f} (epoch {facts['best_epoch']})")
    return result


def _subset(data: Any, keep: Any) -> Any:
    from policies.dataset_train import LoggedRemovals

    return LoggedRemovals(**{k: v[keep] for k, v in vars(data).items()})

"""`clutternav train`: SAC on `ClutterNav/Removal-v0`, exporting the removability critic.

``--algo her`` trains the SAC+HER baseline instead (`policies.her_train`, on the goal variant
`policies.her_env.GoalRemovalEnv`, one env) and exports its actor (.pt + .json)."""

from __future__ import annotations

import argparse
import functools
import os
import shlex
import sys
from pathlib import Path
from typing import Any


def add_args(p: argparse.ArgumentParser) -> None:
    """Train the removability critic with SAC (stable-baselines3)."""
    from twin import args as types
    from twin.sim.scenarios import SCENARIOS

    p.add_argument(
        "--algo",
        choices=("sac", "her"),
        default="sac",
        help="sac: the removability critic; her: the goal-conditioned SAC+HER baseline",
    )
    p.add_argument("--mode", choices=("delete", "physical"), default="delete")
    p.add_argument("--features", choices=("paper", "extended"), default=None,
                   help="per-object features: the paper's 11 (the default), or those plus 7 on support and room "
                        "(twin.rl.support); --from-dataset keeps the start critic's")
    p.add_argument("--source", choices=("truth", "perception"), default="truth")
    p.add_argument("--steps", type=types.int_range(1, 10**9), default=None,
                   help="environment steps in total (SAC; not with --from-labels)")
    p.add_argument(
        "--scenarios",
        type=types.name_list(SCENARIOS, "scenario"),
        default="clutter",
        help="training scenarios, comma-separated (clutter draws 10-35 objects per episode)",
    )
    p.add_argument("--envs", type=types.int_range(1, 256), default=1,
                   help="parallel environments (processes, or Ray actors)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="where the environments run: local processes or Ray actors (embedded unless --address)")
    p.add_argument("--address", default=None, help="HOST:PORT of a running Ray cluster's head (--backend ray)")
    p.add_argument("--seed", type=types.seed, default=0)
    p.add_argument("--out", required=True, help="critic weights file (.pt)")
    p.add_argument("--log-dir", default=None, help="checkpoints and progress.csv (default: runs/train_<mode>)")
    p.add_argument("--checkpoint-every", type=types.int_range(1), default=500)
    p.add_argument("--resume", default=None, help="checkpoint .zip to resume from")
    p.add_argument("--init-critic", default=None, help="warm-start the Q networks from this critic file")
    p.add_argument("--learning-starts", type=types.int_range(0), default=100)
    p.add_argument("--max-episode-steps", type=types.int_range(1, 1000), default=40)
    p.add_argument("--plot", default=None, help="write the training curve as PNG")
    p.add_argument("--json", action="store_true")
    from policies.commands.train_dataset import add_dataset_args
    from policies.commands.train_labels import add_label_args

    add_label_args(p)
    add_dataset_args(p)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from twin.errors import UsageError
    from twin.io import check_file, check_out_dir, check_writable
    from twin.rl.env import RemovalEnv

    out = check_writable(args.out, ".pt", what="--out")
    if args.plot is not None:
        check_writable(args.plot, ".png", what="--plot")  # before the training, not after it
    command = "clutternav " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:] else "clutternav train"
    if args.from_dataset:
        from policies.commands.train_dataset import run_from_dataset

        return run_from_dataset(args, out, command)
    from policies.commands.train_labels import LABEL_DEFAULTS

    args.features = args.features or "paper"
    for k, v in LABEL_DEFAULTS.items():  # SAC and --from-labels: the labels' training defaults
        if getattr(args, k) is None:
            setattr(args, k, v)
    if args.from_labels:
        if args.steps is not None or args.algo != "sac":
            raise UsageError("--from-labels trains on the labels' removals: --steps and --algo her do not apply")
        if args.backend != "local" or args.envs != 1:
            raise UsageError("--from-labels trains in this process: --backend and --envs do not apply")
        from policies.commands.train_labels import run_from_labels

        return run_from_labels(args, out, command)
    if args.steps is None:
        raise UsageError("--steps is required (environment steps of SAC), or --from-labels DIR")
    starts = args.learning_starts if args.algo != "her" else max(args.learning_starts, args.max_episode_steps + 1)
    if starts >= args.steps:
        her = " (--algo her starts after one episode: --max-episode-steps + 1)" if args.algo == "her" else ""
        raise UsageError(f"--learning-starts {starts} must be below --steps {args.steps}{her}: no update would run "
                         "and an untrained critic would be written as if trained")
    cores = os.cpu_count() or 1
    if args.backend == "local" and not 1 <= args.envs <= cores:
        raise UsageError(f"--envs must be within 1..{cores} (the cores of this machine), got {args.envs}")
    if args.backend == "ray" and not 1 <= args.envs <= 256:
        raise UsageError(f"--envs must be within 1..256 Ray actors, got {args.envs}")
    if args.address and args.backend != "ray":
        raise UsageError("--address needs --backend ray")
    if args.backend == "ray":
        from policies.ray_cluster import check_reachable, import_ray

        import_ray()
        if args.address:
            check_reachable(args.address, 10.0)
    if args.init_critic:
        check_file(args.init_critic, "--init-critic")
        from policies.weights import load_critic

        load_critic(args.init_critic)  # readable, its metadata and parameters sound: before any folder exists
    if args.resume:
        from policies.sac import check_checkpoint

        check_checkpoint(check_file(args.resume, "checkpoint"))
    log_dir = check_out_dir(args.log_dir or f"runs/train_{args.mode}", what="--log-dir")
    scenarios = tuple(args.scenarios)
    RemovalEnv(mode=args.mode, source=args.source, scenarios=scenarios)  # validates the names now
    env_fn = functools.partial(
        RemovalEnv, mode=args.mode, source=args.source, scenarios=scenarios, max_steps=args.max_episode_steps,
        features=args.features,
    )
    if args.algo == "her":
        return _run_her(args, out, command)
    if args.backend == "ray":
        from policies.ray_cluster import connect

        with connect(args.address, args.envs):
            return _train(args, env_fn, out, log_dir, command)
    return _train(args, env_fn, out, log_dir, command)


def _train(args: argparse.Namespace, env_fn: Any, out: Path, log_dir: Path, command: str) -> dict[str, Any]:
    from policies.sac import train
    from twin.io import check_writable

    path = train(
        env_fn,
        args.steps,
        n_envs=args.envs,
        seed=args.seed,
        out=out,
        checkpoint_every=args.checkpoint_every,
        resume_from=args.resume,
        log_dir=log_dir,
        progress=not args.json,
        removal_mode=args.mode,
        command=command,
        learning_starts=args.learning_starts,
        init_critic=args.init_critic,
        backend=args.backend,
    )
    result: dict[str, Any] = {
        "weights": str(path),
        "log_dir": str(log_dir),
        "mode": args.mode,
        "steps": args.steps,
        "seed": args.seed,
        "backend": args.backend,
    }
    if args.plot:
        from policies.plots import plot_training

        result["plot"] = str(
            plot_training(log_dir, check_writable(args.plot, ".png", what="--plot"),
                          title=f"SAC critic, {args.mode} removals")
        )
    if not args.json:
        print(f"critic written to {path} (logs in {log_dir})")
    return result


def _run_her(args: argparse.Namespace, out: Path, command: str) -> dict[str, Any]:
    from policies.her_env import GoalRemovalEnv
    from policies.her_train import plot_her_training, train_her
    from twin.errors import UsageError
    from twin.io import check_out_dir, check_writable

    if args.envs != 1:
        raise UsageError(f"--algo her trains on one env (SB3's HER buffer), got --envs {args.envs}")
    log_dir = check_out_dir(args.log_dir or f"runs/train_her_{args.mode}", what="--log-dir")
    scenarios = tuple(args.scenarios)
    env_fn = functools.partial(GoalRemovalEnv, mode=args.mode, source=args.source, max_steps=args.max_episode_steps,
                               scenarios=scenarios)  # the scenarios asked for (it trained on clutter only before)
    path = train_her(
        env_fn,
        args.steps,
        seed=args.seed,
        out=out,
        checkpoint_every=args.checkpoint_every,
        resume_from=args.resume,
        log_dir=log_dir,
        progress=not args.json,
        command=command,
        removal_mode=args.mode,
        learning_starts=max(args.learning_starts, args.max_episode_steps + 1),
    )
    result: dict[str, Any] = {
        "weights": str(path),
        "log_dir": str(log_dir),
        "mode": args.mode,
        "steps": args.steps,
        "seed": args.seed,
        "algo": "her",
    }
    if args.plot:
        png = check_writable(args.plot, ".png", what="--plot")
        result["plot"] = str(plot_her_training(log_dir, png, title=f"SAC+HER, {args.mode} removals"))
    if not args.json:
        print(f"SAC+HER actor written to {path} (logs in {log_dir})")
    return result

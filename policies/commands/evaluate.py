"""`clutternav eval`: the paper's tables on the twin (removals to the target, disturbance)."""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from pathlib import Path
from typing import Any


def _scenario_problem(name: str) -> str | None:
    """Why ``name`` is no eval scenario (None: it is one): a cuboid scenario, or a YCB scenario
    with an optional target kind (ycb:<kind>, mixed[:<kind>], ycb_surface[:<kind>], ...)."""
    from twin.sim.scenarios import DATA_SCENARIOS, SCENARIOS

    base, _, target = name.partition(":")
    if base == "ycb" and target:
        return None
    if base in DATA_SCENARIOS and base != "ycb" and (target or ":" not in name):
        return None
    if base in SCENARIOS and not target and ":" not in name:
        return None
    if base in SCENARIOS:
        return f"scenario {name!r}: {base} takes no target kind (only YCB scenarios do, e.g. ycb:hammer)"
    data = ", ".join(f"{d}[:<kind>]" for d in DATA_SCENARIOS if d != "ycb")
    return (f"unknown scenario {name!r}; allowed: {', '.join(SCENARIOS)}, ycb:<target kind> (e.g. ycb:hammer), "
            f"{data}")


def add_args(p: argparse.ArgumentParser) -> None:
    """Evaluate policies over scenarios (paper-style tables, plots)."""
    from twin import args as types

    p.add_argument("--scenarios", type=types.name_list(what="scenario", check=_scenario_problem),
                   default="clutter,pyramid,stack,wall")
    p.add_argument("--policies", type=types.name_list(what="policy"),
                   default="clutternav,random,conservative,geometric")
    p.add_argument("--trials", type=int, default=10, help="trials per scenario and policy (1..10000)")
    p.add_argument("--mode", choices=("delete", "physical"), default="delete")
    p.add_argument("--source", choices=("truth", "perception"), default="truth")
    p.add_argument("--workers", type=types.int_range(1, 1024), default=1)
    p.add_argument("--seed", type=types.seed, default=1000, help="scenario seed of trial 0")
    p.add_argument("--max-steps", type=types.int_range(1, 1000), default=40)
    p.add_argument("--weights", default=None, help="critic file (default: the shipped critic of --mode)")
    p.add_argument("--any-object", action="store_true",
                   help="offer every object, graspable or not (the paper's deletion setting)")
    p.add_argument("--ycb-dir", default=None,
                   help="YCB models for ycb:<target> scenarios, e.g. ycb:hammer (or $CLUTTERNAV_YCB_DIR)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local worker processes, or Ray tasks (an embedded instance unless --address)")
    p.add_argument("--address", default=None, help="HOST:PORT of a running Ray cluster's head (--backend ray)")
    p.add_argument("--out", default=None, help="output folder (config.json, trials.jsonl, results.*)")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier run in --out (else it resumes)")
    p.add_argument("--reuse", type=types.non_empty, default=None, metavar="DIR",
                   help="take the trials of policies that do not read the critic (random, geometric, sac_her, "
                        "oracle) from an earlier run under the same settings; one per policy is re-run and must match")
    p.add_argument("--report", default=None, metavar="DIR",
                   help="only regenerate the results files of DIR from its trials.jsonl")
    p.add_argument("--lookahead-budget", type=types.int_range(1, 100000), default=24,
                   help="label removals per decision of the lookahead reference policy (>= 1)")
    p.add_argument("--dataset", default=None, metavar="DIR",
                   help="also write every trial's episode into one LeRobot v3 dataset at DIR (a new folder; "
                        "--mode physical; each trial's episode is also kept in OUT/episodes, which a resumed "
                        "run gathers again)")
    p.add_argument("--json", action="store_true")
    from twin.commands.skill_args import add_skill_args

    add_skill_args(p)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from policies.evaluation import EvalConfig, aggregate, run_all
    from policies.registry import POLICIES
    from policies.trial_log import TrialLog, prepare
    from twin.args import SEED_MAX
    from twin.errors import UsageError
    from twin.io import check_dir, check_file, check_out_dir

    if args.report and args.dataset:
        raise UsageError("--dataset records a run's episodes; --report only regenerates a report")
    if args.report:
        return _report(check_dir(args.report, "--report"), args.json)
    if not args.out:
        raise UsageError("--out is required (or --report DIR to regenerate a report)")
    if args.reuse and Path(args.reuse).resolve() == Path(args.out).resolve():
        raise UsageError("--reuse names the --out folder itself; an interrupted run resumes without it")
    check_out_dir(args.out)  # before any trial: a run that cannot be written is not started
    scenarios, policies = tuple(args.scenarios), tuple(args.policies)
    for s in scenarios:
        problem = _scenario_problem(s)
        if problem is not None:
            raise UsageError(problem)
    for pol in policies:
        if pol not in POLICIES:
            raise UsageError(f"unknown policy {pol!r}; allowed: {', '.join(POLICIES)}")
    if "lookahead" in policies and args.mode != "physical":
        raise UsageError("the lookahead reference searches physical removals: it needs --mode physical")
    if not scenarios or not policies:
        raise UsageError("give at least one scenario and one policy")
    if not 1 <= args.trials <= 10000:
        raise UsageError(f"--trials must be in 1..10000, got {args.trials}")
    if args.max_steps < 1:
        raise UsageError(f"--max-steps must be >= 1, got {args.max_steps}")
    if args.seed + args.trials - 1 > SEED_MAX:
        raise UsageError(f"--seed {args.seed} + --trials {args.trials} runs past the last seed {SEED_MAX}")
    if args.dataset:
        if args.mode != "physical":
            raise UsageError("--dataset records the robot's frames: it needs --mode physical")
        if args.address:
            raise UsageError("--dataset with --address: the cluster's workers would write their episodes on their "
                             "own disks; run it on this machine (--backend local, or ray without --address)")
        check_out_dir(args.dataset, what="--dataset", new=True)
    from twin.commands.skill_args import skill_from_args

    skill_from_args(args)  # validates the skill's options before any trial
    cores = os.cpu_count() or 1
    if args.backend == "local" and not 1 <= args.workers <= cores:
        raise UsageError(f"--workers must be within 1..{cores} (the cores of this machine), got {args.workers}")
    if args.backend == "ray" and args.workers < 1:
        raise UsageError(f"--workers must be >= 1 (the embedded Ray instance's CPUs), got {args.workers}")
    if args.address and args.backend != "ray":
        raise UsageError("--address needs --backend ray")
    if args.backend == "ray":
        from policies.ray_cluster import check_reachable, import_ray

        import_ray()  # says how to install Ray when it is missing
        if args.address:
            check_reachable(args.address, 10.0)  # before anything is written
    if args.weights:
        check_file(args.weights, "critic weights")
    from policies.registry import READS_CRITIC

    weights, weights_sha = None, ""
    if args.weights or any(p in READS_CRITIC for p in policies):
        from policies.weights import file_sha256, load_critic, recorded_path, shipped_weights

        path = Path(args.weights) if args.weights else shipped_weights(args.mode)
        load_critic(path)  # fail early on a bad file, even when no policy would read it
        if any(p in READS_CRITIC for p in policies):  # the run records exactly which file it used
            weights, weights_sha = recorded_path(path), file_sha256(path)
    ycb_dir = args.ycb_dir or os.environ.get("CLUTTERNAV_YCB_DIR")
    if any(s.startswith("ycb:") for s in scenarios):
        from twin.sim.ycb import resolve_dir

        ycb_dir = str(resolve_dir(ycb_dir))  # a clear error when there is no YCB folder
    _check_layouts(scenarios, args.seed, ycb_dir)
    cfg = EvalConfig(scenarios, policies, args.trials, args.mode, args.source, args.seed, args.max_steps, weights,
                     ycb_dir=ycb_dir, feasibility=not args.any_object, predict=args.predict,
                     predict_mode=args.predict_mode, push=not args.no_push, push_length=args.push_length,
                     extended_search=args.mode == "physical" and not args.no_extended_search,  # deletion grasps nothing
                     contact_force=args.contact_force, weights_sha256=weights_sha,
                     lookahead_budget=args.lookahead_budget,
                     episodes_dir=str(Path(args.out) / "episodes") if args.dataset else "")
    out = Path(args.out)
    from policies.backends import make_backend

    backend = make_backend(args.backend, args.workers, args.address)
    reused = _reused(check_dir(args.reuse, "--reuse"), cfg, backend) if args.reuse else {}
    done = prepare(out, cfg, args.overwrite)  # refuses a folder holding another configuration
    command = "clutternav " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    resumed = len(done)
    with TrialLog(out) as log:
        for key, rec in reused.items():
            if key not in done:
                done[key] = rec
                log.append(rec)
        records = run_all(cfg, args.workers, progress=not args.json, backend=backend, done=done,
                          on_record=log.append)
    rows = aggregate(records, cfg)
    files = _write_results(out, records, rows, cfg, command)
    summary = _summary(records, rows, files, args.json, resumed=resumed, reused=len(done) - resumed)
    if args.dataset:
        summary["dataset"] = _gather_dataset(cfg, records, Path(args.dataset), args.json)
    return summary


def _gather_dataset(cfg: Any, records: list[dict[str, Any]], out: Path, as_json: bool) -> dict[str, Any]:
    """The trials' episodes (`policies.evaluation.episode_dir`, task order) as one dataset at ``out``;
    trials that failed, or were reused from another run, have none and are named."""
    from policies.evaluation import Task, episode_dir
    from twin.dataset.reader import open_dataset, read_episodes
    from twin.dataset.writer import write_dataset
    from twin.errors import UsageError

    episodes, missing = [], []
    for r in records:
        folder = episode_dir(cfg, Task(r["scenario"], r["policy"], r["trial"], r["scenario_seed"]))
        if r.get("error") or not folder.is_dir():
            missing.append(f"{r['scenario']}/{r['policy']}/{r['trial']}")
            continue
        episodes.extend(read_episodes(open_dataset(folder, "trial episode")))
    if not episodes:
        raise UsageError(f"--dataset: no trial left an episode ({len(missing)} failed or reused)")
    written = write_dataset(episodes, out)
    written["without_episode"] = missing
    if not as_json:
        print(f"dataset: {out} ({written['episodes']} episodes, {written['frames']} frames, "
              f"{written['bytes'] / 1e6:.2f} MB)" + (f"; no episode for {len(missing)} trials" if missing else ""))
    return written


def _reused(source: Path, cfg: Any, backend: Any) -> dict[Any, dict[str, Any]]:
    """``--reuse``: the reusable trials of ``source``, spot-checked on this code before anything is written."""
    from policies.reuse import reusable, spot_check

    reused = reusable(source, cfg)
    if not reused:
        return {}
    print(f"--reuse {source}: {len(reused)} trials; re-running one per policy to check they reproduce",
          file=sys.stderr)
    return spot_check(reused, cfg, backend)


def _check_layouts(scenarios: tuple[str, ...], seed: int, ycb_dir: str | None) -> None:
    """Lay out every scenario of trial 0 (cheap: no physics) so that a bad target kind, an
    empty or broken YCB folder or a bad object count stops the run before the first trial."""
    from policies.evaluation import split_scenario
    from twin.sim.scenarios import DATA_SCENARIOS, layout

    for s in scenarios:
        base, target = split_scenario(s)
        opts = {"ycb_dir": ycb_dir} if base in DATA_SCENARIOS else {}
        layout(base, seed, None, target, **opts)


def _write_results(out: Path, records: list[dict[str, Any]], rows: list[dict[str, Any]], cfg: Any,
                   command: str) -> dict[str, str]:
    """results.json/.csv/.md/.png all-or-nothing: written in a staging folder, moved when all are."""
    from policies.report import write_all
    from twin.io import atomic_files

    with atomic_files(out) as stage:
        staged = write_all(stage, records, rows, cfg, command)
    return {k: str(out / Path(v).name) for k, v in staged.items()}


def _report(folder: Path, as_json: bool) -> dict[str, Any]:
    """Regenerate results.* from ``folder``'s config.json and trials.jsonl."""
    from policies.eval_files import load_config, read_results
    from policies.evaluation import aggregate, tasks
    from policies.trial_log import CONFIG, read_trials
    from twin.errors import DataError, UsageError

    if not (folder / CONFIG).exists():  # a FIFO or a folder in its place: the reader says so
        raise UsageError(f"{folder} holds no evaluation run ({CONFIG} missing)")
    cfg = load_config(folder / CONFIG)
    done = read_trials(folder)
    order = {(t.scenario, t.policy, t.trial): i for i, t in enumerate(tasks(cfg))}
    records = sorted((r for k, r in done.items() if k in order), key=lambda r: order[(r["scenario"], r["policy"],
                                                                                        r["trial"])])
    if not records:
        raise UsageError(f"{folder}/trials.jsonl holds no finished trial")
    rows = aggregate(records, cfg)
    command = f"clutternav eval --report {folder}" + (
        f" ({len(records)} of {len(order)} trials)" if len(records) < len(order) else "")
    before = ""  # keep the command of the run that made the trials, when an earlier report names it
    if (folder / "results.json").exists():
        try:
            before = str(read_results(folder / "results.json").get("command", ""))
        except DataError:  # a doctored report: regenerating it from the trials is what --report is for
            before = ""
    if before and "--report" not in before:
        command = before
    files = _write_results(folder, records, rows, cfg, command)
    return _summary(records, rows, files, as_json, resumed=0)


def _summary(records: list[dict[str, Any]], rows: list[dict[str, Any]], files: dict[str, str], as_json: bool,
             resumed: int, reused: int = 0) -> dict[str, Any]:
    failed = sum(1 for r in records if r.get("error"))
    keys = ("scenario", "policy", "trials", "removals_mean", "removals_std", "disturbance_mean_m",
            "disturbance_std_m", "success_rate")
    summary = [{k: r[k] for k in keys} for r in rows]
    if not as_json:
        print(Path(files["md"]).read_text())
        print(f"{failed} of {len(records)} trials crashed" if failed else f"all {len(records)} trials ran"
              + (f" ({resumed} from an earlier, interrupted run)" if resumed else "")
              + (f" ({reused} reused, --reuse)" if reused else ""))
        print("written: " + ", ".join(files.values()))
    return {"results": summary, "crashed": failed, "resumed": resumed, "reused": reused, "files": files}

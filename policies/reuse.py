"""Trials carried over from an earlier evaluation run, for the policies that do not read the critic.

A new critic changes what ClutterNav and the conservative policy do, not what the random,
geometric, SAC+HER or oracle policies do: their episodes depend on the scenario seed, the
episode seed and the removal skill only. ``clutternav eval --reuse DIR`` therefore takes those
policies' trials from ``DIR`` instead of re-running them, when ``DIR`` measured them under the
same settings (every `EvalConfig` key but ``weights``, ``policies``, ``scenarios`` and
``trials``), so a critic comparison costs only the critic's own trials.

Reuse is only honest while the code still produces those records, so `spot_check` re-runs the
first reused trial of every reused policy and refuses the reuse when any measured field differs
(an episode is deterministic in its seeds: the same code gives the same record, float for float).
Reused records carry ``reused_from`` (the folder), checked ones also ``reuse_checked``; the
report says which cells were reused.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from policies.eval_files import read_config
from policies.evaluation import JOB, EvalConfig, Task, tasks
from policies.registry import READS_CRITIC
from policies.trial_log import CONFIG, EXECUTION_KEYS, Key, config_dict, read_trials
from twin.errors import UsageError

# Keys that may differ between the two runs: what is run, the critic the reused policies ignore,
# and where `eval --dataset` kept its episodes (recording them changes no measurement).
FREE_KEYS = frozenset({"weights", "weights_sha256", "policies", "scenarios", "trials", "lookahead_budget",
                       "episodes_dir"})
# What an episode measured; the spot check compares these (timings and the trial's bookkeeping differ).
MEASURED = ("target", "success", "removals", "attempts", "failures", "disturbance_m", "moved", "end",
            "stuck_reason", "moved_far", "pushes", "predictions", "prediction_matches")


def reusable(source: Path, cfg: EvalConfig) -> dict[Key, dict[str, Any]]:
    """The finished trials of ``source`` that ``cfg`` would run for a policy outside
    `READS_CRITIC`, marked ``reused_from``; a clear error when ``source`` measured otherwise."""
    cfg_path = source / CONFIG
    if not cfg_path.is_file():
        raise UsageError(f"--reuse {source}: no evaluation run there ({CONFIG} missing)")
    have = {k: v for k, v in read_config(cfg_path).items() if k not in EXECUTION_KEYS}  # newer keys: defaults
    want = config_dict(cfg)
    differ = sorted(k for k in (set(have) | set(want)) - FREE_KEYS if have.get(k) != want.get(k))
    if differ:
        shown = "; ".join(f"{k}: {have.get(k)!r} there, {want.get(k)!r} now" for k in differ[:4])
        raise UsageError(f"--reuse {source} measured under other settings ({shown})")
    wanted = {(t.scenario, t.policy, t.trial) for t in tasks(cfg) if t.policy not in READS_CRITIC}
    return {k: {**r, "reused_from": str(source)} for k, r in read_trials(source).items()
            if k in wanted and not r.get("error")}


def differences(old: dict[str, Any], new: dict[str, Any]) -> dict[str, tuple[Any, Any]]:
    """The measured fields on which two records of one trial differ (floats to 1e-9 relative)."""
    out = {}
    for k in MEASURED:
        a, b = old.get(k), new.get(k)
        if isinstance(a, float) and isinstance(b, float) and math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12):
            continue
        if a != b:
            out[k] = (a, b)
    return out


def spot_check(reused: dict[Key, dict[str, Any]], cfg: EvalConfig, backend: Any) -> dict[Key, dict[str, Any]]:
    """Re-run the first reused trial of each policy on ``backend``; returns ``reused`` with the
    checked records marked ``reuse_checked``, or raises `UsageError` naming the first trial whose
    record this code no longer reproduces."""
    first: dict[str, Key] = {}
    for key in sorted(reused, key=lambda k: (k[2], k[0])):
        first.setdefault(key[1], key)
    todo = [Task(s, p, k, cfg.seed0 + k) for s, p, k in first.values()]
    rerun: dict[Key, dict[str, Any]] = {}
    backend.run(JOB, cfg, todo, lambda r: rerun.__setitem__((r["scenario"], r["policy"], int(r["trial"])), r))
    out = dict(reused)
    for key in first.values():
        new = rerun.get(key, {"error": "not run"})
        if new.get("error"):
            raise UsageError(f"--reuse: re-running {'/'.join(map(str, key))} failed ({new['error']})")
        diff = differences(reused[key], new)
        if diff:
            shown = "; ".join(f"{k} {a!r} there, {b!r} now" for k, (a, b) in list(diff.items())[:3])
            raise UsageError(f"--reuse {reused[key]['reused_from']}: trial {'/'.join(map(str, key))} does not "
                             f"reproduce on this code ({shown}); re-run those policies instead")
        out[key] = {**reused[key], "reuse_checked": True}
    return out

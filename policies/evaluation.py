"""Evaluation harness: scenarios × policies × trials, in worker processes, with paper-style tables.

Trial ``k`` of every scenario uses scenario seed ``seed0 + k`` for every policy (paired
comparison: all policies face the same piles). A trial that raises is recorded with its seed and
the error; the run goes on. Aggregates per (scenario, policy): removals to reach the target
(mean ± std over trials that reached it; the paper's metric), disturbance (sum of D_total over
the episode, m), success rate (target removed within the cap), grasp failures by reason, time.
"""

from __future__ import annotations

import math
import os
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from policies.backends import Job, LocalBackend
from policies.stats import bootstrap_ci, paired_test

# The paper's Tables I and II (100 trials each), for the side-by-side columns.
PAPER_REMOVALS = {
    "clutter": {
        "random": (15.63, 8.93),
        "conservative": (16.27, 8.73),
        "clutternav": (8.11, 10.22),
        "sac_her": (16.86, 7.94),
    },
    "pyramid": {
        "random": (16.06, 8.52),
        "conservative": (16.99, 8.36),
        "clutternav": (8.8, 11.32),
        "sac_her": (15.25, 8.86),
    },
    "stack": {"random": (5.84, 2.72), "conservative": (5.47, 2.68), "clutternav": (5.1, 2.71), "sac_her": (5.63, 2.79)},
    "wall": {
        "random": (14.64, 8.12),
        "conservative": (15.55, 8.36),
        "clutternav": (8.45, 10.29),
        "sac_her": (14.86, 8.63),
    },
}
# Tables III and IV (YCB, 50 trials): Blue Moon bottle ~ mustard_bottle, soap ~ foam_brick, hammer.
PAPER_REMOVALS.update({
    "ycb:mustard_bottle": {"random": (13.18, 8.35), "conservative": (8.25, 4.73), "clutternav": (4.03, 3.57),
                           "sac_her": (14.6, 9.2)},
    "ycb:foam_brick": {"random": (14.4, 7.64), "conservative": (15.0, 0.0), "clutternav": (7.03, 2.63),
                       "sac_her": (15.3, 9.21)},
    "ycb:hammer": {"random": (15.34, 8.38), "conservative": (10.32, 6.46), "clutternav": (2.68, 2.25),
                   "sac_her": (15.04, 7.62)},
})
PAPER_DISTURBANCE = {
    "clutter": {
        "random": (0.27, 0.18),
        "conservative": (0.05, 0.08),
        "clutternav": (0.02, 0.06),
        "sac_her": (0.36, 0.22),
    },
    "pyramid": {
        "random": (0.83, 0.80),
        "conservative": (0.006, 0.003),
        "clutternav": (0.11, 0.15),
        "sac_her": (0.83, 0.75),
    },
    "stack": {
        "random": (1.04, 0.53),
        "conservative": (0.08, 0.03),
        "clutternav": (0.08, 0.03),
        "sac_her": (1.01, 0.56),
    },
    "wall": {
        "random": (1.26, 0.67),
        "conservative": (0.037, 0.012),
        "clutternav": (0.13, 0.16),
        "sac_her": (1.52, 0.81),
    },
}


def split_scenario(name: str) -> tuple[str, str | None]:
    """``"ycb:hammer"`` -> (``"ycb"``, target kind ``"hammer"``); cuboid names have no target."""
    base, _, target = name.partition(":")
    return base, (target or None)


@dataclass(frozen=True)
class EvalConfig:
    scenarios: tuple[str, ...]
    policies: tuple[str, ...]
    trials: int
    mode: str = "delete"
    source: str = "truth"
    seed0: int = 1000
    max_steps: int = 40
    weights: str | None = None  # critic file; None = the shipped one for ``mode`` (new runs record the file)
    objects: int | None = None
    ycb_dir: str | None = None  # for ``ycb:<target kind>`` scenarios
    feasibility: bool = True  # offer policies only what the removal skill can grasp
    predict: int = 0  # physical: grasp candidates tried on a twin before acting (0: off)
    predict_mode: str = "snapshot"  # snapshot (the twin's own physics) or shadow (a twin from the boxes)
    push: bool = True  # physical: the skill may push when nothing is graspable
    push_length: float = 0.04  # m
    contact_force: float = 15.0  # N, guarded descent threshold
    lookahead_budget: int = 24  # label removals per decision of the lookahead reference
    weights_sha256: str = ""  # of ``weights``, recorded when the run starts; workers refuse another file
    fault_kill_once: str = ""  # test hook "scenario|policy|trial": that trial's first start kills its process
    episodes_dir: str = ""  # eval --dataset: each trial's episode written here as a one-episode dataset
    # physical: the skill's extended grasp search (twin.skill.extended_search). None: the mode's default (on for
    # physical runs, off for deletion, which grasps nothing), resolved when the config is made; False for runs
    # recorded before it existed (their config.json has no such key: `policies.eval_files.checked_config`)
    extended_search: bool | None = None

    def __post_init__(self) -> None:
        if self.extended_search is None:
            object.__setattr__(self, "extended_search", self.mode == "physical")

    def skill(self) -> Any:
        """The removal skill's parameters for physical episodes (`twin.skill.skill.SkillParams`)."""
        from twin.skill.push import PushParams
        from twin.skill.skill import SkillParams
        from twin.skill.tip import TipParams

        return SkillParams(contact_force=self.contact_force,  # --no-push: no tip either
                           push=PushParams(length=self.push_length) if self.push else None,
                           tip=TipParams() if self.push else None, extended_search=bool(self.extended_search))

    def predictor(self) -> Any:
        from twin.skill.predict import PredictParams

        return PredictParams(candidates=self.predict, mode=self.predict_mode) if self.predict > 0 else None


@dataclass(frozen=True)
class Task:
    scenario: str
    policy: str
    trial: int
    scenario_seed: int


def tasks(cfg: EvalConfig) -> list[Task]:
    return [Task(s, p, k, cfg.seed0 + k) for s in cfg.scenarios for k in range(cfg.trials) for p in cfg.policies]


_WORKER: dict[str, Any] = {}


def _init_worker(cfg: EvalConfig) -> None:
    """Ready this process for ``cfg`` (one torch thread, no env yet); a no-op when it already is."""
    import torch

    if "cfg" in _WORKER and _WORKER["cfg"] == cfg:
        return
    torch.set_num_threads(1)
    _WORKER.clear()
    _WORKER["cfg"] = cfg
    _WORKER["env"] = None


def _critic(cfg: EvalConfig) -> Any:
    if "critic" not in _WORKER:
        from policies.weights import file_sha256, load_critic, resolve_weights, shipped_weights

        path = resolve_weights(cfg.weights) if cfg.weights else shipped_weights(cfg.mode)
        if cfg.weights_sha256 and file_sha256(path) != cfg.weights_sha256:
            raise RuntimeError(f"critic weights {path} changed since the run started (SHA-256 differs from "
                               f"the one in config.json)")
        _WORKER["critic"] = load_critic(path)[0]
    return _WORKER["critic"]


def run_task(task: Task, attempt: int = 1) -> dict[str, Any]:
    """One trial (in a worker). Never raises: errors become a record with ``error``."""
    from policies.registry import READS_CRITIC, make_policy
    from twin.rl.env import RemovalEnv
    from twin.rl.episode import run_episode

    cfg: EvalConfig = _WORKER["cfg"]
    base = {"scenario": task.scenario, "policy": task.policy, "trial": task.trial, "scenario_seed": task.scenario_seed}
    if cfg.fault_kill_once == f"{task.scenario}|{task.policy}|{task.trial}" and attempt == 1:
        os._exit(17)  # fault injection (tests): the worker process dies in the middle of this trial
    try:
        if _WORKER.get("env") is None:
            opts = {"ycb_dir": cfg.ycb_dir} if cfg.ycb_dir else {}
            _WORKER["env"] = RemovalEnv(mode=cfg.mode, source=cfg.source, max_steps=cfg.max_steps,
                                        scenario_options=opts, skill=cfg.skill(), predict=cfg.predictor())
        env = _WORKER["env"]
        policy = make_policy(task.policy, _critic(cfg) if task.policy in READS_CRITIC else None, env,
                             {"lookahead_budget": cfg.lookahead_budget})
        scenario, target = split_scenario(task.scenario)
        capture = None
        if cfg.episodes_dir:
            from twin.dataset.capture import EpisodeCapture

            capture = EpisodeCapture("twin", meta={"policy": task.policy, "trial": task.trial})
        res = run_episode(env, policy, task.policy, scenario, task.scenario_seed, cfg.objects,
                          max_steps=cfg.max_steps, seed=task.trial, target=target, feasibility=cfg.feasibility,
                          decision_info=policy.info if capture is not None else None,
                          on_start=capture.on_start if capture is not None else None,
                          before_step=capture.before_step if capture is not None else None,
                          on_step=capture.on_step if capture is not None else None)
        if capture is not None:
            _write_episode(capture.finish(env, res), episode_dir(cfg, task))
        return {**res.to_json(), **base, "error": ""}
    except Exception as exc:  # recorded, the run goes on
        _WORKER["env"] = None
        return {**base, "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc(limit=3)}


def episode_dir(cfg: EvalConfig, task: Task) -> Path:
    """Where ``eval --dataset`` keeps ``task``'s episode (a one-episode LeRobot dataset) until
    the run gathers them into one dataset."""
    return Path(cfg.episodes_dir) / f"{task.scenario.replace(':', '_')}__{task.policy}__{task.trial:05d}"


def _write_episode(episode: Any, folder: Path) -> None:
    """``episode`` as a one-episode dataset at ``folder`` (a retried trial replaces its earlier one)."""
    import shutil

    from twin.dataset.writer import write_dataset

    if folder.exists():
        shutil.rmtree(folder)
    write_dataset([episode], folder)


JOB = Job(_init_worker, run_task)  # what a backend runs in its workers


def run_all(cfg: EvalConfig, workers: int, progress: bool = True, backend: Any = None,
            done: dict[Any, dict[str, Any]] | None = None,
            on_record: Callable[[dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
    """Run every task not in ``done`` (records of an earlier, interrupted run) on ``backend``
    (default: `LocalBackend` with ``workers``), handing each new record to ``on_record`` (the
    trial log) as it arrives; returns all records in task order."""
    from tqdm import tqdm

    done = dict(done or {})
    every = tasks(cfg)
    todo = [t for t in every if (t.scenario, t.policy, t.trial) not in done]
    bar = tqdm(total=len(every), initial=len(every) - len(todo), desc="eval", unit="trial", disable=not progress)
    results = list(done.values())

    def collect(r: dict[str, Any]) -> None:
        results.append(r)
        if on_record is not None:
            on_record(r)
        bar.update(1)

    try:
        (backend or LocalBackend(workers)).run(JOB, cfg, todo, collect)
    finally:
        bar.close()
    key = {(t.scenario, t.policy, t.trial): i for i, t in enumerate(every)}
    return sorted(results, key=lambda r: key[(r["scenario"], r["policy"], r["trial"])])


def _mean_std(values: Sequence[float]) -> tuple[float, float]:
    if not values:
        return math.nan, math.nan
    a = np.asarray(values, float)
    return float(a.mean()), float(a.std())


def _by_kind(records: list[dict[str, Any]]) -> dict[str, dict[str, int]]:
    """Attempts and removals per object kind, summed over the records that have them (records
    made before ``by_kind`` was recorded have none)."""
    out: dict[str, dict[str, int]] = {}
    for r in records:
        for kind, t in r.get("by_kind", {}).items():
            acc = out.setdefault(kind, {"attempts": 0, "removed": 0})
            acc["attempts"] += int(t["attempts"])
            acc["removed"] += int(t["removed"])
    return dict(sorted(out.items()))


def aggregate(records: list[dict[str, Any]], cfg: EvalConfig) -> list[dict[str, Any]]:
    rows = []
    for s in cfg.scenarios:
        for p in cfg.policies:
            rs = [r for r in records if r["scenario"] == s and r["policy"] == p]
            ok = [r for r in rs if not r.get("error")]
            reached = [r for r in ok if r["success"]]
            rem_m, rem_s = _mean_std([r["removals"] for r in reached])
            dis_m, dis_s = _mean_std([r["disturbance_m"] for r in ok])
            failures: dict[str, int] = {}
            attempts = sum(r["attempts"] for r in ok)
            for r in ok:
                for k, v in r["failures"].items():
                    failures[k] = failures.get(k, 0) + v
            rows.append(
                {
                    "scenario": s,
                    "policy": p,
                    "trials": len(rs),
                    "crashed": len(rs) - len(ok),
                    "removals_mean": rem_m,
                    "removals_std": rem_s,
                    "disturbance_mean_m": dis_m,
                    "disturbance_std_m": dis_s,
                    "success_rate": len(reached) / len(ok) if ok else math.nan,
                    "grasp_success_rate": 1.0 - sum(failures.values()) / attempts if attempts else math.nan,
                    "failures": failures,
                    "episode_time_mean_s": _mean_std([r["wall_time_s"] for r in ok])[0],
                    "sim_time_mean_s": _mean_std([r["sim_time_s"] for r in ok])[0],
                    "moved_far_mean": _mean_std([r.get("moved_far", 0) for r in ok])[0],
                    "stuck": sum(r.get("end") == "stuck" for r in ok),
                    "capped": sum(r.get("end") == "cap" for r in ok),
                    "pushes": sum(r.get("pushes", 0) for r in ok),
                    "predictions": sum(r.get("predictions", 0) for r in ok),
                    "prediction_match_rate": (sum(r.get("prediction_matches", 0) for r in ok)
                                              / max(sum(r.get("predictions", 0) for r in ok), 1)
                                              if any(r.get("predictions") for r in ok) else math.nan),
                    "by_kind": _by_kind(ok),
                    "by_kind_trials": sum("by_kind" in r for r in ok),
                    "seeds": sorted({r["scenario_seed"] for r in rs}),
                    "retried": sum(int(r.get("starts", 1)) > 1 for r in rs),
                    "removals_ci95": bootstrap_ci([r["removals"] for r in reached]),
                    "disturbance_ci95": bootstrap_ci([r["disturbance_m"] for r in ok]),
                }
            )
    for reference in PAIRED_REFERENCES:
        _paired(rows, records, reference)
    return rows


PAIRED_REFERENCES = ("clutternav", "clutternav_exposure")  # the policies every other is tested against


def _paired(rows: list[dict[str, Any]], records: list[dict[str, Any]], reference: str = "clutternav") -> None:
    """Each row of another policy gets ``vs_<reference>``: paired Wilcoxon tests on the same
    seeds for removals (both reached the target) and disturbance (both finished)."""
    def by_seed(s: str, p: str, key: str, reached: bool) -> dict[int, float]:
        return {int(r["scenario_seed"]): float(r[key]) for r in records
                if r["scenario"] == s and r["policy"] == p and not r.get("error") and (r["success"] or not reached)}

    for row in rows:
        s, p = row["scenario"], row["policy"]
        if p == reference or not any(r["policy"] == reference for r in records):
            continue
        row[f"vs_{reference}"] = {
            "removals": paired_test(by_seed(s, p, "removals", True), by_seed(s, reference, "removals", True)),
            "disturbance": paired_test(by_seed(s, p, "disturbance_m", False),
                                       by_seed(s, reference, "disturbance_m", False)),
        }


PAPER_DISTURBANCE.update({
    "ycb:mustard_bottle": {"random": (0.37, 0.22), "conservative": (0.06, 0.05), "clutternav": (0.02, 0.03),
                           "sac_her": (0.35, 0.26)},
    "ycb:foam_brick": {"random": (0.26, 0.14), "conservative": (0.009, 0.014), "clutternav": (0.021, 0.034),
                       "sac_her": (0.138, 0.11)},
    "ycb:hammer": {"random": (0.38, 0.42), "conservative": (0.08, 0.18), "clutternav": (0.008, 0.014),
                   "sac_her": (0.253, 0.606)},
})

"""Dense-label generation as a backend job (local worker processes or Ray, `policies.backends`).

A run is a `LabelConfig`; its tasks (`twin.rl.labels.LabelTask`) are the scenarios × scenes,
scene ``k`` of a scenario with seed ``seed0 + k`` and the behaviour policy
``behaviours[k % len(behaviours)]`` (a mix of policies, so the states cover what each of them
visits). Workers label a task (`twin.rl.labels.Labeller`) and return its arrays; the driver
writes each as a shard (`twin.rl.label_store`) the moment it arrives, so an interrupted run
resumes with the shards it has: no duplicates, no gaps (a task is either a complete shard or
labelled again).
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from policies.backends import Job, LocalBackend
from twin.rl.labels import LabelTask


@dataclass(frozen=True)
class LabelConfig:
    scenarios: tuple[str, ...]
    scenes: int  # per scenario
    depth: int  # labelled states per scene at most
    behaviours: tuple[str, ...] = ("random", "geometric", "clutternav")
    seed0: int = 20000
    weights: str | None = None  # the critic of critic-reading behaviours (None: the shipped physical one)
    contact_force: float = 15.0  # N, the guarded descent's threshold (as `clutternav eval`)

    def to_json(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def tasks(cfg: LabelConfig) -> list[LabelTask]:
    """Scene by scene across the scenarios (a run stopped early still covers them all)."""
    return [LabelTask(s, cfg.behaviours[k % len(cfg.behaviours)], k, cfg.seed0 + k, cfg.depth)
            for k in range(cfg.scenes) for s in cfg.scenarios]


_WORKER: dict[str, Any] = {}


def _init_worker(cfg: LabelConfig) -> None:
    import torch

    if _WORKER.get("cfg") == cfg:
        return
    torch.set_num_threads(1)
    _WORKER.clear()
    _WORKER["cfg"] = cfg


def _labeller(cfg: LabelConfig) -> Any:
    if "labeller" not in _WORKER:
        from twin.rl.env import RemovalEnv
        from twin.rl.labels import Labeller
        from twin.skill.skill import SkillParams

        env = RemovalEnv(mode="physical", source="truth", features="extended")
        _WORKER["labeller"] = Labeller(env, SkillParams(contact_force=cfg.contact_force))
    return _WORKER["labeller"]


def _behaviour(cfg: LabelConfig, name: str, env: Any) -> Callable[..., int]:
    from policies.registry import READS_CRITIC, make_policy

    critic = None
    if name in READS_CRITIC:
        if "critic" not in _WORKER:
            from policies.weights import load_critic, shipped_weights

            _WORKER["critic"] = load_critic(cfg.weights or shipped_weights("physical"))[0]
        critic = _WORKER["critic"]
    return make_policy(name, critic, env)


def run_task(task: LabelTask, attempt: int = 1) -> dict[str, Any]:
    """Label one task (in a worker). Never raises: an error becomes a record with ``error``."""
    cfg: LabelConfig = _WORKER["cfg"]
    base = {"scenario": task.scenario, "policy": task.policy, "trial": task.trial,
            "scenario_seed": task.scenario_seed, "key": task.key}
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    try:
        lab = _labeller(cfg)
        arrays = lab.label_task(task, _behaviour(cfg, task.policy, lab.env))
        return {**base, "arrays": arrays, "wall_s": time.perf_counter() - t0,
                "cpu_s": time.process_time() - cpu0, "error": ""}
    except Exception as exc:  # recorded, the run goes on
        _WORKER.pop("labeller", None)
        return {**base, "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc(limit=4)}


JOB = Job(_init_worker, run_task)


def run_labels(cfg: LabelConfig, out: Path, backend: Any = None, progress: bool = True,
               code_commit: str = "unknown") -> dict[str, Any]:
    """Label every task of ``cfg`` without a complete shard in ``out``; returns counts."""
    from tqdm import tqdm

    from twin.rl.features import N_MAX
    from twin.rl.label_store import done_keys, open_store, write_shard

    open_store(out, cfg.to_json(), N_MAX, code_commit)
    every = tasks(cfg)
    have = done_keys(out)
    todo = [t for t in every if t.key not in have]
    bar = tqdm(total=len(every), initial=len(every) - len(todo), desc="labels", unit="scene", disable=not progress)
    stats: dict[str, Any] = {"tasks": len(every), "resumed": len(every) - len(todo), "written": 0, "errors": [],
                             "labels": 0, "states": 0, "wall_s": 0.0, "cpu_s": 0.0}

    def collect(rec: dict[str, Any]) -> None:
        bar.update(1)
        if rec.get("error"):
            stats["errors"].append({k: rec[k] for k in ("key", "error") if k in rec})
            return
        arrays = rec["arrays"]
        task = next(t for t in every if t.key == rec["key"])
        write_shard(out, task, arrays, {"wall_s": round(rec["wall_s"], 3), "cpu_s": round(rec["cpu_s"], 3),
                                        "code_commit": code_commit, "starts": int(rec.get("starts", 1))})
        stats["written"] += 1
        stats["labels"] += int(np.asarray(arrays["labelled"]).sum()) if arrays else 0
        stats["states"] += len(arrays.get("step", [])) if arrays else 0
        stats["wall_s"] += float(rec["wall_s"])
        stats["cpu_s"] += float(rec["cpu_s"])
        bar.set_postfix(labels=stats["labels"])

    try:
        (backend or LocalBackend(1)).run(JOB, cfg, todo, collect)
    finally:
        bar.close()
    return stats

"""Where evaluation trials run: local worker processes, or Ray tasks on a cluster.

A trial is a `Job`: ``init(cfg)`` prepares a worker process once (idempotent: it re-initialises
only for a new configuration), ``run(task, attempt)`` turns one task into one record and never
raises (an error becomes a record) — for evaluation `policies.evaluation.JOB`. Both backends run
the same functions on the same tasks, so the same configuration gives the same records
whichever runs it; they differ only in who calls it:

* `LocalBackend` — ``workers`` processes (forkserver; `policies.worker_pool`, which a Ctrl-C
  always stops), or this process when ``workers == 1``;
* `RayBackend` — one Ray task per trial (``num_cpus=1``), on an embedded local instance or a
  cluster (`policies.ray_cluster`). A worker process that dies mid-trial is retried by Ray
  (``max_retries``); every start of a trial is counted by a small Ray actor, and the record
  carries ``starts`` (1 when it ran once) so a retry is visible in the results.

Each backend hands every finished record to ``on_result`` as it arrives (the trial log appends
it, the progress bar advances).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from policies.ray_cluster import connect

OnResult = Callable[[dict[str, Any]], None]
BACKENDS = ("local", "ray")


@dataclass(frozen=True)
class Job:
    """The two module-level functions a backend calls in its workers (picklable by reference)."""

    init: Callable[[Any], None]  # init(cfg): ready this process for cfg (no-op when it already is)
    run: Callable[..., dict[str, Any]]  # run(task, attempt=1) -> record; never raises


@dataclass
class LocalBackend:
    workers: int = 1

    def run(self, job: Job, cfg: Any, todo: list[Any], on_result: OnResult) -> None:
        if self.workers <= 1:
            job.init(cfg)
            for t in todo:
                on_result(job.run(t))
            return
        from policies.worker_pool import run_pool  # one pipe per worker: Ctrl-C always ends it

        run_pool(self.workers, job.init, cfg, job.run, todo, on_result)


class _Ledger:
    """Counts the starts of each trial (a Ray actor): a count above 1 is a retry."""

    def __init__(self) -> None:
        self.starts: dict[str, int] = {}

    def start(self, key: str) -> int:
        self.starts[key] = self.starts.get(key, 0) + 1
        return self.starts[key]


def _ray_trial(job: Job, cfg: Any, task: Any, ledger: Any) -> dict[str, Any]:
    import ray

    attempt = ray.get(ledger.start.remote(f"{task.scenario}|{task.policy}|{task.trial}"))
    job.init(cfg)
    return {**job.run(task, attempt=attempt), "starts": attempt}


@dataclass
class RayBackend:
    address: str | None = None
    workers: int = 2  # CPUs of the embedded instance (a cluster brings its own)
    retries: int = 2
    connect_timeout_s: float = 10.0

    def run(self, job: Job, cfg: Any, todo: list[Any], on_result: OnResult) -> None:
        if not todo:
            return
        with connect(self.address, self.workers, self.connect_timeout_s) as conn:
            ray = conn.ray
            ledger = ray.remote(num_cpus=0)(_Ledger).remote()
            trial = ray.remote(num_cpus=1, max_retries=self.retries, retry_exceptions=False)(_ray_trial)
            refs = {trial.remote(job, cfg, t, ledger): t for t in todo}
            pending = list(refs)
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                try:
                    on_result(ray.get(done[0]))
                except ray.exceptions.RayError as exc:  # retries used up: recorded, the run goes on
                    t = refs[done[0]]
                    on_result({"scenario": t.scenario, "policy": t.policy, "trial": t.trial,
                               "scenario_seed": t.scenario_seed, "starts": self.retries + 1,
                               "error": f"{type(exc).__name__}: {str(exc).splitlines()[0]}"})


def make_backend(name: str, workers: int, address: str | None) -> LocalBackend | RayBackend:
    return RayBackend(address, workers) if name == "ray" else LocalBackend(workers)

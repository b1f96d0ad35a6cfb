"""Ray as the execution backend, measured: evaluation trials per minute and critic-training
environment steps per second, local processes against Ray on an embedded local instance.

* Evaluation: the same deletion evaluation (``--scenarios``, random policy, ``--trials`` per
  scenario, seeds from 1000) on the local backend with 1 worker, and on Ray with 1 and 2 CPUs.
  Prints trials/min, the speed-up of 2 Ray CPUs over 1 (aim ≥ 1.8×) and Ray's overhead per
  trial ((Ray 1 CPU − local 1 worker) wall time / trials, start-up included and apart).
* Training: SAC on ``delete`` stacks for ``--train-steps`` steps with ``--envs`` 1 and 2, local
  and Ray actors: environment steps per second (SAC updates included, as `clutternav train`).
* Memory: the peak resident memory of a process that ran one physical clutter trial (what a
  Ray node needs per CPU it offers).

Usage: ``python benchmarks/bench_ray.py [--trials 6] [--train-steps 300] [--json]`` — on a quiet
machine (both cores are used).
"""

from __future__ import annotations

import argparse
import functools
import os
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # embedded instance on loopback

from policies.backends import LocalBackend, RayBackend
from policies.evaluation import EvalConfig, run_all
from twin.stdout import print_record


def bench_eval(scenarios: tuple[str, ...], trials: int) -> dict[str, Any]:
    cfg = EvalConfig(scenarios, ("random",), trials, mode="delete")
    out: dict[str, Any] = {"trials": len(scenarios) * trials}
    backends = (("local_1", LocalBackend(1)), ("ray_1", RayBackend(None, 1)), ("ray_2", RayBackend(None, 2)))
    for label, backend in backends:
        t = time.perf_counter()
        records = run_all(cfg, 1, progress=False, backend=backend)
        wall = time.perf_counter() - t
        assert not any(r.get("error") for r in records), [r["error"] for r in records if r.get("error")]
        out[label] = {"wall_s": round(wall, 2), "trials_per_min": round(60 * len(records) / wall, 2),
                      "episode_s_sum": round(sum(r["wall_time_s"] for r in records), 2)}
    out["ray_speedup_2_over_1"] = round(out["ray_2"]["trials_per_min"] / out["ray_1"]["trials_per_min"], 2)
    out["ray_overhead_per_trial_s"] = round((out["ray_1"]["wall_s"] - out["local_1"]["wall_s"]) / out["trials"], 3)
    return out


def bench_memory() -> dict[str, Any]:
    """Peak resident memory of a worker that ran one physical clutter trial (this process)."""
    import resource

    from policies.evaluation import Task, _init_worker, run_task

    _init_worker(EvalConfig(("clutter",), ("geometric",), 1, mode="physical"))
    rec = run_task(Task("clutter", "geometric", 0, 1000))
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"physical_clutter_trial_peak_rss_mb": round(peak_mb), "trial_ok": not rec.get("error")}


def bench_train(steps: int) -> dict[str, Any]:
    from policies.ray_cluster import connect
    from policies.sac import train
    from twin.rl.env import RemovalEnv

    env_fn = functools.partial(RemovalEnv, mode="delete", scenarios=("stack",), max_steps=10)
    out: dict[str, Any] = {"steps": steps}
    for backend in ("local", "ray"):
        for n in (1, 2):
            with tempfile.TemporaryDirectory() as tmp:
                kw = dict(n_envs=n, out=Path(tmp) / "c.pt", checkpoint_every=10 * steps, log_dir=Path(tmp) / "log",
                          progress=False, learning_starts=50, batch_size=64, backend=backend)
                t = time.perf_counter()
                if backend == "ray":
                    with connect(None, n):
                        train(env_fn, steps, **kw)  # type: ignore[arg-type]
                else:
                    train(env_fn, steps, **kw)  # type: ignore[arg-type]
                wall = time.perf_counter() - t
            out[f"{backend}_{n}"] = {"wall_s": round(wall, 2), "env_steps_per_s": round(steps / wall, 2)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="stack,clutter")
    ap.add_argument("--trials", type=int, default=6)
    ap.add_argument("--train-steps", type=int, default=300)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.trials < 1 or args.train_steps < 60:
        ap.exit(2, "bench_ray: error: --trials must be >= 1 and --train-steps >= 60\n")
    scenarios = tuple(s for s in args.scenarios.split(",") if s)
    result = {"eval": bench_eval(scenarios, args.trials), "train": bench_train(args.train_steps),
              "memory": bench_memory()}
    print_record(result, indent=2 if args.json else 1)


if __name__ == "__main__":
    main()

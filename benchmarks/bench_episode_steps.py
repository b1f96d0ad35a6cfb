"""Time of one episode step (offer → policy → physical removal) in YCB piles beside the cuboid
clutter, on one core, and where it goes.

    python benchmarks/bench_episode_steps.py [--ycb-dir DIR] [--seeds 7300-7302] [--steps 6]
                                             [--scenarios clutter,ycb:mustard_bottle,...] [--json]

For every scenario and seed a physical ClutterNav episode (the shipped physical critic, ground
truth, the default skill) runs for at most ``--steps`` removals. A step is timed from the end of
the previous one (or the episode's start) to the end of its removal: the offer (what the skill
can grasp, push or tip), the policy, and the removal with its settling. Wall time and process
CPU time are both printed (CPU time does not grow when other work shares the machine), and the
CPU time is split into the offer's feasibility checks, the skill's grasp ranking, IK planning
and physics stepping (the rest: the policy, observation, bookkeeping). The ratio of each YCB
scenario's median step to the cuboid clutter's is the number the issue asks for (≤ 5).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path
from typing import Any

from twin.stdout import print_record

DEFAULT_SCENARIOS = "clutter,ycb:mustard_bottle,ycb:foam_brick,ycb:hammer"


class Clock:
    """CPU seconds spent inside wrapped functions, by label (nested calls are not double-counted)."""

    def __init__(self) -> None:
        self.spent: dict[str, float] = {}
        self._depth = 0
        self._undo: list[tuple[Any, str, Any]] = []

    def restore(self) -> None:
        """Put the wrapped functions back."""
        for owner, attr, fn in reversed(self._undo):
            setattr(owner, attr, fn)
        self._undo.clear()

    def wrap(self, owner: Any, attr: str, label: str) -> None:
        fn = getattr(owner, attr)
        self._undo.append((owner, attr, fn))

        def timed(*a: Any, **k: Any) -> Any:
            if self._depth:
                return fn(*a, **k)
            self._depth += 1
            t = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                self._depth -= 1
                self.spent[label] = self.spent.get(label, 0.0) + time.process_time() - t

        setattr(owner, attr, timed)


def run(scenario: str, seed: int, steps: int, ycb_dir: str) -> list[dict[str, Any]]:
    import twin.rl.offer as offer_module
    import twin.skill.skill as skill_module
    from policies.evaluation import EvalConfig, _critic, _init_worker, split_scenario
    from policies.registry import make_policy
    from twin.rl.env import RemovalEnv
    from twin.rl.episode import run_episode
    from twin.sim.scene import Scene

    cfg = EvalConfig((scenario,), ("clutternav",), 1, mode="physical", ycb_dir=ycb_dir)
    _init_worker(cfg)
    env = RemovalEnv(mode="physical", skill=cfg.skill(), scenario_options={"ycb_dir": ycb_dir})
    policy = make_policy("clutternav", _critic(cfg), env)
    clock = Clock()
    for attr in ("graspable", "pushable", "explorable"):
        clock.wrap(offer_module.Feasibility, attr, "offer")
    clock.wrap(skill_module, "rank_grasps", "ranking")
    clock.wrap(Scene, "step", "physics")
    rows: list[dict[str, Any]] = []
    mark: dict[str, Any] = {}

    def start(env: Any) -> None:
        mark.update(wall=time.perf_counter(), cpu=time.process_time(), spent=dict(clock.spent),
                    ik=env.rig.arm.ik_time_s)

    def step(env: Any, rec: Any) -> None:
        now_w, now_c = time.perf_counter(), time.process_time()
        split = {k: clock.spent.get(k, 0.0) - mark["spent"].get(k, 0.0) for k in ("offer", "ranking", "physics")}
        split["ik"] = env.rig.arm.ik_time_s - mark["ik"]  # wall, of the planning (no other work inside it)
        rows.append({"scenario": scenario, "seed": seed, "object": rec.object, "outcome": rec.outcome["outcome"],
                     "wall_s": now_w - mark["wall"], "cpu_s": now_c - mark["cpu"],
                     **{f"{k}_cpu_s": v for k, v in split.items()}})
        start(env)

    base, target = split_scenario(scenario)
    try:
        run_episode(env, policy, "clutternav", base, seed, None, max_steps=steps, seed=0, target=target,
                    on_start=start, on_step=step)
    finally:
        clock.restore()
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    from twin.sim.ycb import ENV_DIR

    ap.add_argument("--ycb-dir", default=os.environ.get(ENV_DIR) or str(Path(__file__).resolve().parents[1]
                                                                         / "../shared/ycb"))
    ap.add_argument("--seeds", default="7300-7302", help="A-B or A (scenario seeds)")
    ap.add_argument("--steps", type=int, default=6, help="removals per episode (1..40)")
    ap.add_argument("--scenarios", default=DEFAULT_SCENARIOS)
    ap.add_argument("--all-cores", action="store_true", help="do not pin the process to one core")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    lo, _, hi = args.seeds.partition("-")
    if not (lo.isdigit() and (not hi or hi.isdigit())) or not 1 <= args.steps <= 40:
        ap.error("--seeds must be A-B or A (integers), --steps in 1..40")
    seeds = list(range(int(lo), int(hi or lo) + 1))
    if not args.all_cores and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    rows = [r for sc in args.scenarios.split(",") for s in seeds for r in run(sc, s, args.steps, args.ycb_dir)]
    summary: dict[str, Any] = {"seeds": args.seeds, "steps": args.steps, "per_scenario": {}}
    for sc in args.scenarios.split(","):
        mine = [r for r in rows if r["scenario"] == sc]
        if not mine:
            continue
        med = {k: round(statistics.median(r[k] for r in mine), 3)
               for k in ("wall_s", "cpu_s", "offer_cpu_s", "ranking_cpu_s", "ik_cpu_s", "physics_cpu_s")}
        summary["per_scenario"][sc] = {"steps": len(mine), "median": med,
                                       "outcomes": {o: sum(r["outcome"] == o for r in mine)
                                                    for o in sorted({r["outcome"] for r in mine})}}
    ref = summary["per_scenario"].get("clutter")
    if ref:
        for v in summary["per_scenario"].values():
            v["cpu_ratio_to_clutter"] = round(v["median"]["cpu_s"] / ref["median"]["cpu_s"], 2)
            v["wall_ratio_to_clutter"] = round(v["median"]["wall_s"] / ref["median"]["wall_s"], 2)
    if args.json:
        print_record({**summary, "rows": rows}, indent=1)
        return
    for sc, v in summary["per_scenario"].items():
        m = v["median"]
        print(f"{sc:20s} {v['steps']:3d} steps: median {m['wall_s']:.2f} s wall, {m['cpu_s']:.2f} s CPU "
              f"(offer {m['offer_cpu_s']:.2f}, ranking {m['ranking_cpu_s']:.2f}, IK {m['ik_cpu_s']:.2f}, "
              f"physics {m['physics_cpu_s']:.2f}); x{v.get('cpu_ratio_to_clutter', 1.0)} clutter's CPU, "
              f"x{v.get('wall_ratio_to_clutter', 1.0)} its wall time; {v['outcomes']}")


if __name__ == "__main__":
    main()

"""How right is the `blocked` verdict? At a stuck end, the objects judged blocked, tried anyway.

An episode (the exposure planner, physical removals, ground-truth boxes; the trial of
``clutternav eval --seed S0`` whose scenario seed is ``seed``, episode seed ``seed - S0``) is run
to its end. When it ends ``stuck``, every remaining object whose verdict is "no pinch (blocked)"
(`twin.rl.offer.why_stuck`: each candidate's fingers would land on a neighbour on the way down)
is removed from the same stuck state (`twin.sim.scene.Scene.snapshot`, restored before each) with
its default search's blocked candidates, least retreat first, as if they were feasible (`remove_physical(...,
candidates=...)`: the guarded descent, slip watch and scoring of a normal removal). Prints each
object's outcome, disturbance and objects moved beyond 5 cm, and the totals: how many the check
refused that the physical skill removes, and how many of those attempts disturb the pile.

Usage: ``python benchmarks/bench_blocked_forced.py --cases ycb:hammer:6000,ycb:mustard_bottle:6005
[--seed0 6000] [--ycb-dir DIR] [--json]`` (validation seeds only: the cases are episodes that
end stuck in `results/validation/ycb_v2`).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from twin.errors import UsageError
from twin.sim.ycb import ENV_DIR
from twin.stdout import print_record

FAR_M = 0.05  # an attempt that moved the pile by more than this (D_total) "disturbed" it


def _options(scenario: str, ycb_dir: str) -> dict[str, str]:
    """The scenario's options: the YCB folder for the scenarios that read one."""
    from twin.sim.scenarios import DATA_SCENARIOS

    return {"ycb_dir": ycb_dir} if scenario in DATA_SCENARIOS else {}


def parse_cases(text: str) -> list[tuple[str, int]]:
    """``scenario[:target]:seed,...`` -> [(scenario, seed)], checked."""
    out = []
    for item in filter(None, text.split(",")):
        scenario, _, seed = item.rpartition(":")
        if not scenario or not seed.isdigit():
            raise UsageError(f"--cases: each case is SCENARIO[:TARGET]:SEED, got {item!r}")
        out.append((scenario, int(seed)))
    if not out:
        raise UsageError("--cases: give at least one case")
    return out


def forced(scene: Any, arm: Any, gripper: Any, name: str, params: Any) -> dict[str, Any]:
    """``name`` removed from the current state with its blocked candidates taken as feasible."""
    from twin.skill.grasp_rank import rank_grasps
    from twin.skill.removal import remove_physical

    box = scene.true_boxes([name])[0]
    others = scene.true_boxes([n for n in scene.present if n != name])
    blocked = sorted((g for g in rank_grasps(box, others, params.grasp) if g.reason == "blocked"),
                     key=lambda g: g.retreat)
    for g in blocked:
        g.feasible, g.reason = True, ""
    if not blocked:
        return {"object": name, "outcome": "no_blocked_candidate", "disturbance_m": 0.0, "moved_far": 0}
    out, _ = remove_physical(scene, arm, gripper, name, box, others, params, candidates=blocked)
    return {"object": name, "outcome": out.outcome, "disturbance_m": round(out.disturbance_m, 4),
            "moved_far": out.moved_far, "retreat_mm": round(blocked[0].retreat * 1000, 1)}


def run_case(scenario: str, seed: int, seed0: int, ycb_dir: str) -> dict[str, Any]:
    from policies.evaluation import EvalConfig, split_scenario
    from policies.registry import make_policy
    from policies.weights import load_critic, shipped_weights
    from twin.rl.env import RemovalEnv
    from twin.rl.episode import run_episode

    name, target = split_scenario(scenario)
    opts = _options(name, ycb_dir)
    cfg = EvalConfig((scenario,), ("clutternav_exposure",), 1, mode="physical", ycb_dir=opts.get("ycb_dir"))
    env = RemovalEnv(mode="physical", source="truth", max_steps=cfg.max_steps, scenario_options=opts,
                     skill=cfg.skill())
    policy = make_policy("clutternav_exposure", load_critic(shipped_weights("physical"))[0], env)
    res = run_episode(env, policy, "clutternav_exposure", name, seed, max_steps=cfg.max_steps, seed=seed - seed0,
                      target=target)
    row: dict[str, Any] = {"case": f"{scenario}:{seed}", "end": res.end, "removals": res.removals, "objects": []}
    if res.end == "stuck":
        scene, snap = env.rig.scene, env.rig.snapshot()
        for obj, why in res.stuck_objects.items():
            if "(blocked)" in why:
                env.rig.restore(snap)
                row["objects"].append(forced(scene, env.arm, env.gripper, obj, env.skill))
    env.close()
    return row


def main() -> None:
    import torch

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", required=True)
    ap.add_argument("--seed0", type=int, default=6000)
    ap.add_argument("--ycb-dir", default=os.environ.get(ENV_DIR) or str(Path(__file__).resolve().parents[1]
                                                                         / "../shared/ycb"))
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    try:
        cases = parse_cases(args.cases)
        if any(seed < args.seed0 for _, seed in cases):
            raise UsageError(f"--cases: every seed must be >= --seed0 {args.seed0}")
        from policies.evaluation import split_scenario
        from twin.sim.scenarios import layout

        for scenario, seed in cases:  # a bad scenario, target or folder: stop before any episode
            name, target = split_scenario(scenario)
            layout(name, seed, None, target, **_options(name, args.ycb_dir))
    except UsageError as exc:
        ap.exit(2, f"bench_blocked_forced: error: {exc}\n")
    torch.set_num_threads(1)
    rows = []
    for scenario, seed in cases:
        rows.append(run_case(scenario, seed, args.seed0, args.ycb_dir))
        if not args.json:
            print(f"{rows[-1]['case']}: {rows[-1]['end']} after {rows[-1]['removals']} removals", flush=True)
            for o in rows[-1]["objects"]:
                print(f"  {o['object']}: {o['outcome']}, D {o['disturbance_m'] * 100:.1f} cm, "
                      f"{o['moved_far']} moved > 5 cm", flush=True)
    tried = [o for r in rows for o in r["objects"]]
    removed = [o for o in tried if o["outcome"] == "success"]
    summary = {"cases": [r["case"] for r in rows], "blocked_tried": len(tried), "removed": len(removed),
               "removed_cleanly": sum(o["disturbance_m"] <= FAR_M for o in removed),
               "disturbed_beyond_5cm": sum(o["disturbance_m"] > FAR_M for o in tried),
               "outcomes": {k: sum(o["outcome"] == k for o in tried) for k in sorted({o["outcome"] for o in tried})},
               "runs": rows}
    if args.json:
        print_record(summary, indent=1)
    else:
        print(f"{summary['removed']} of {summary['blocked_tried']} blocked objects removed when tried anyway "
              f"({summary['removed_cleanly']} with D_total <= 5 cm); {summary['disturbed_beyond_5cm']} attempts "
              f"moved the pile by more than 5 cm; outcomes {summary['outcomes']}")


if __name__ == "__main__":
    main()

"""`clutternav score`: every object's critic score, influence toward the target, and the choice."""

from __future__ import annotations

import argparse
from typing import Any


def add_args(p: argparse.ArgumentParser) -> None:
    """Print the critic's score, the planner's influence and combined score per object."""
    from twin import args as types
    from twin.commands.scene import add_ycb_args
    from twin.sim.scenarios import ALL_SCENARIOS

    p.add_argument("--scenario", required=True, type=types.choice(ALL_SCENARIOS, "scenario"),
                   help=f"one of: {', '.join(ALL_SCENARIOS)}")
    p.add_argument("--seed", type=types.seed, default=0)
    p.add_argument("--objects", type=int, default=None)
    p.add_argument("--target", type=types.non_empty, default=None)
    p.add_argument("--mode", choices=("delete", "physical"), default="delete", help="which shipped critic")
    p.add_argument("--source", choices=("truth", "perception"), default="truth")
    p.add_argument("--weights", default=None)
    p.add_argument("--json", action="store_true")
    add_ycb_args(p)


def run(args: argparse.Namespace) -> dict[str, Any]:
    import numpy as np

    from policies.baselines import SlotBoxes
    from policies.planner import plan
    from policies.weights import load_critic, shipped_weights
    from twin.commands.scene import ycb_options
    from twin.rl.env import RemovalEnv
    from twin.rl.episode import feasible_slots
    from twin.sim.scenarios import layout

    opts = ycb_options(args)
    layout(args.scenario, args.seed, args.objects, args.target, **opts)  # bad count, target, YCB folder: now
    critic, _ = load_critic(args.weights or shipped_weights(args.mode))
    env = RemovalEnv(mode="delete", source=args.source,  # scoring moves nothing: no robot needed
                     scenario_options={k: v for k, v in opts.items() if v is not None},
                     features=critic.feature_set or "paper")  # the columns this critic reads
    env.reset(
        seed=args.seed,
        options={"scenario": args.scenario, "scenario_seed": args.seed, "objects": args.objects, "target": args.target},
    )
    obs = env.last
    assert obs is not None and env.scenario is not None
    feas = feasible_slots(obs) & obs.valid
    target = obs.target_slot if obs.target_slot is not None else int(np.flatnonzero(obs.valid)[0])
    d = plan(
        critic,
        obs.obs,
        target,
        SlotBoxes.from_boxes(obs.boxes, env.n_max).pos,
        feas if feas.any() else None,
        np.random.default_rng(args.seed),
    )
    objects: list[dict[str, Any]] = []
    for i in np.flatnonzero(obs.valid):
        objects.append(
            {
                "slot": int(i),
                "name": obs.names[i] or f"det_{i:02d}",
                "q": round(float(d.q[i]), 5),
                "influence": round(float(d.influence[i]), 6),
                "score": round(float(d.score[i]), 5),
                "feasible": bool(feas[i]),
                "target": bool(i == target),
            }
        )
    choice = obs.names[d.choice] or f"det_{d.choice:02d}"
    if not args.json:
        print(f"{args.scenario} seed {args.seed}: target {env.scenario.target}; choice {choice}")
        print(f"{'object':>8} {'Q':>9} {'influence':>10} {'score':>6} feasible")
        for o in sorted(objects, key=lambda o: -o["score"]):
            mark = " <- target" if o["target"] else (" <- choice" if o["name"] == choice else "")
            print(f"{o['name']:>8} {o['q']:9.4f} {o['influence']:10.5f} {o['score']:6.3f} {o['feasible']!s:>8}{mark}")
    return {
        "scenario": args.scenario,
        "seed": args.seed,
        "target": env.scenario.target,
        "choice": choice,
        "objects": objects,
    }

"""Print the records of fixed in-process twin episodes as JSON, to compare two checkouts.

Run it in two checkouts (``PYTHONPATH=<checkout> python scripts/compare_twin_episodes.py``) and
compare the outputs byte for byte: equal output means the twin's physical episodes (truth and
perception, with and without prediction, pushes, stuck ends) are unchanged. Wall times are left
out (they differ run to run). Usage: ``python scripts/compare_twin_episodes.py [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import os

CASES = [("pyramid", 0, "truth", None, 3, "geometric"), ("pyramid", 0, "perception", None, 3, "geometric"),
         ("clutter", 1, "truth", None, 6, "random"), ("clutter", 1, "perception", None, 6, "random"),
         ("hw_perimeter", 0, "truth", None, 6, "random"), ("wall", 0, "truth", None, 4, "random"),
         ("hw_occluded", 2, "truth", "snapshot", 3, "random"), ("pyramid", 1, "perception", "shadow", 3, "random"),
         ("pyramid", 1003, "truth", None, 40, "geometric"), ("hw_occluded", 1003, "perception", None, 14, "geometric")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="the first four cases only")
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    from policies.registry import make_policy
    from twin.rl.env import RemovalEnv
    from twin.rl.episode import run_episode
    from twin.skill.predict import PredictParams

    out = {}
    for scenario, seed, source, predict, steps, policy in CASES[: 4 if args.quick else None]:
        pred = None if predict is None else PredictParams(candidates=2, mode=predict)
        env = RemovalEnv(mode="physical", source=source, predict=pred)
        res = run_episode(env, make_policy(policy, None, env), policy, scenario, seed, max_steps=steps)
        env.close()
        record = res.to_json(with_steps=True)
        record.pop("wall_time_s")
        for step in record["steps"]:
            step["outcome"].pop("wall_time_s", None)
            if step["outcome"].get("prediction"):  # added by this change: not in older records
                step["outcome"]["prediction"].pop("disturbance_error_m", None)
        out[f"{scenario}-{seed}-{source}-{predict}-{policy}"] = record
    print(json.dumps(out, sort_keys=True))


if __name__ == "__main__":
    main()

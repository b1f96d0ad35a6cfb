"""The sim-to-real loop without a real robot, measured (issue 28).

The "real" cell is the twin with deliberately different physics (`twin.sim.offsets.CELLS`, seed 0;
``--cell mild``, the defaults: object friction × 0.55, masses × 1.6, grip force × 0.7, ±15 % per
object; ``--cell harsh``: friction × 0.5, masses × 5.5, pad friction × 0.3, grip force × 0.25,
±30 %).
One process, one physics run at a time:

1. dense labels on the offset cell (`twin.rl.labels.Labeller` on a `RemovalEnv` with the
   offsets; ground truth, scoring only) for the Spearman ρ of each critic — the same measure as
   `clutternav critic-eval`, per scenario over all objects;
2. N_max episodes collected on the offset cell with the exposure planner on the twin-trained
   critic (`critic_physical_set.pt`), captured as a LeRobot v3 dataset (source ``emulated``);
3. for each N: the twin critic fine-tuned on the first N episodes (`policies.dataset_train`,
   the same as ``clutternav train --from-dataset``), N = 0 being the twin critic itself;
4. each critic's ρ on the offset-cell labels and the exposure planner's removals on fresh
   offset-cell episodes (test seeds).

Usage: ``python scripts/sim_to_real.py --out results/sim_to_real --ns 0,10,30 --test 6``
(prints one JSON object; writes ``DIR/loop.json`` — not ``results.json``, the name of an evaluation
folder's file — and ``DIR/curve.csv``; the collected
dataset and the labels go to ``--work``, not committed: they are large).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

SCENARIOS = ("pyramid", "clutter", "hw_occluded")


def episodes_on_cell(cell: Any, critic: Any, seeds: list[tuple[str, int]], max_steps: int, capture: bool
                     ) -> tuple[list[Any], list[Any]]:
    """Run the exposure planner on ``critic`` in the offset cell for each (scenario, seed);
    returns (episode results, captured episodes or [])."""
    from policies.registry import make_policy
    from twin.dataset.capture import EpisodeCapture
    from twin.rl.env import RemovalEnv
    from twin.rl.episode import run_episode

    env = RemovalEnv(mode="physical", source="truth", physics=cell)
    policy = make_policy("clutternav_exposure", critic, env)
    results, caps = [], []
    for scenario, seed in seeds:
        cap = EpisodeCapture("emulated", meta={"policy": "clutternav_exposure"}) if capture else None

        def before(e: Any, slot: int, decision: dict[str, Any], cap: Any = cap) -> None:
            if cap is not None:
                cap.before_step(e, slot, decision)

        res = run_episode(env, policy, "clutternav_exposure", scenario, seed, max_steps=max_steps, seed=seed,
                          decision_info=policy.info, on_start=cap.on_start if cap else None,
                          before_step=before, on_step=cap.on_step if cap else None)
        results.append(res)
        if cap is not None:
            caps.append(cap.finish(env, res))
        print(f"  {scenario} {seed}: {res.removals} removals, target {'out' if res.success else 'in'}, "
              f"{sum(res.failures.values())} failed, {res.wall_time_s:.0f} s", file=sys.stderr, flush=True)
    env.close()
    return results, caps


def episodes_over_protocols(cell: Any, seeds: list[tuple[str, int]], max_steps: int, work: Path,
                            factor: float = 2.5) -> list[Any]:
    """The same collection through the robot's protocols: for each (scenario, seed) the emulated
    cell (`hardware.emulate.twin_server`, serving the offset cell ``cell`` — `clutternav emulate
    --physics-offsets`) on a fresh loopback address, and `clutternav run --dataset` against it
    (ur_rtde, Modbus, the world-state service; the exposure planner on the shipped physical
    critic, truth observations as the in-process collection). One dataset per episode under
    ``work`` (kept: a resumed collection skips what exists); returns the episodes read back."""
    import contextlib
    import io

    from hardware.emulate.loopback import free_loopback_host, free_port
    from hardware.emulate.twin_server import TwinServerConfig, TwinServerProcess
    from twin.cli import main as cli
    from twin.dataset.reader import open_dataset, read_episodes

    work.mkdir(parents=True, exist_ok=True)
    out = []
    for scenario, seed in seeds:
        ds = work / f"{scenario}-{seed}"
        if not ds.exists():
            t = time.perf_counter()
            host = free_loopback_host()
            modbus, state = free_port(host), free_port(host)
            cfg = TwinServerConfig(scenario, seed, host=host, modbus_port=modbus, state_port=state,
                                   realtime_factor=factor, physics=cell)
            with TwinServerProcess(cfg), contextlib.redirect_stdout(io.StringIO()):
                code = cli(["run", "--robot", host, "--gripper", host, "--gripper-port", str(modbus), "--state-port",
                            str(state), "--camera", "twin", "--policy", "clutternav_exposure", "--max-steps",
                            str(max_steps), "--json", "--dataset", str(ds)])
            if code != 0:
                raise SystemExit(f"run --dataset on {scenario} {seed} failed (exit {code})")
            print(f"  protocol {scenario} {seed}: {time.perf_counter() - t:.0f} s", file=sys.stderr, flush=True)
        out += read_episodes(open_dataset(ds))
    return out


def offset_labels(cell: Any, out: Path, scenes: int, depth: int) -> Any:
    """Dense labels of the offset cell (None: the twin's own physics; geometric behaviour),
    stored like `clutternav labels`."""
    from policies.registry import make_policy
    from twin.rl.env import RemovalEnv
    from twin.rl.features import N_MAX
    from twin.rl.label_store import open_store, read_labels, write_shard
    from twin.rl.labels import Labeller, LabelTask

    config = {"cell": cell.to_json() if cell is not None else "twin", "scenes": scenes, "depth": depth,
              "scenarios": list(SCENARIOS)}
    open_store(out, config, N_MAX, "sim_to_real")
    lab = Labeller(RemovalEnv(mode="physical", source="truth", features="extended", physics=cell))
    for k in range(scenes):
        for s in SCENARIOS:
            task = LabelTask(s, "geometric", k, 8000 + k, depth)
            if (out / "shards" / f"{task.key}.json").exists():
                continue
            arrays = lab.label_task(task, make_policy("geometric", None, lab.env))
            if arrays:
                write_shard(out, task, arrays, {})
            print(f"  labels {task.key}", file=sys.stderr, flush=True)
    return read_labels([out], "extended")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/sim_to_real")
    ap.add_argument("--work", default="runs/sim_to_real")
    ap.add_argument("--cell", default="mild", help="the offset cell: a name of twin.sim.offsets.CELLS (mild, harsh)")
    ap.add_argument("--ns", default="0,10,30")
    ap.add_argument("--test", type=int, default=6, help="test episodes per critic (cycling the scenarios)")
    ap.add_argument("--label-scenes", type=int, default=2)
    ap.add_argument("--label-depth", type=int, default=4)
    ap.add_argument("--max-steps", type=int, default=12)
    ap.add_argument("--epochs", type=int, default=40)
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--anchor", type=float, default=1.0)
    ap.add_argument("--collect", choices=("in-process", "protocol"), default="in-process",
                    help="collect on the offset cell in this process, or through the protocols (the emulated "
                         "cell + `run --dataset`; WORK/collect_protocol, loop_protocol.json)")
    ap.add_argument("--twin-labels", action="store_true",
                    help="only: ρ of each critic on labels of the same scenes with the twin's own physics "
                         "(DIR/twin_labels.json; the critics are fine-tuned again, seeded: the same ones)")
    args = ap.parse_args()
    import torch

    from policies.dataset_train import FinetuneConfig, finetune, logged_removals
    from policies.label_train import ranking
    from policies.weights import load_critic, shipped_weights
    from twin.dataset.reader import open_dataset, read_episodes
    from twin.dataset.writer import write_dataset
    from twin.sim.offsets import offset_cell

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    ns = [int(n) for n in args.ns.split(",")]
    out, work = Path(args.out), Path(args.work)
    out.mkdir(parents=True, exist_ok=True)
    work.mkdir(parents=True, exist_ok=True)
    cell = offset_cell(args.cell, seed=0)
    start, _ = load_critic(shipped_weights("physical"))
    print("labels on the offset cell", file=sys.stderr)
    labels = offset_labels(cell, work / "labels_offset", args.label_scenes, args.label_depth)
    ds_dir = work / "collect"
    if args.collect == "protocol":
        seeds = [(SCENARIOS[k % len(SCENARIOS)], 6000 + k) for k in range(max(ns))]
        episodes = episodes_over_protocols(cell, seeds, args.max_steps, work / "collect_protocol")
    elif not ds_dir.exists():
        print(f"collecting {max(ns)} episodes on the offset cell", file=sys.stderr)
        seeds = [(SCENARIOS[k % len(SCENARIOS)], 6000 + k) for k in range(max(ns))]
        _, caps = episodes_on_cell(cell, start, seeds, args.max_steps, capture=True)
        write_dataset(caps, ds_dir)
    if args.collect == "in-process":
        episodes = read_episodes(open_dataset(ds_dir))
    if len(episodes) < max(ns):  # a longer curve: the next seeds in a second folder (the first kept as it is)
        more = work / f"collect_{len(episodes)}-{max(ns) - 1}"
        if not more.exists():
            print(f"collecting episodes {len(episodes)}..{max(ns) - 1} on the offset cell", file=sys.stderr)
            seeds = [(SCENARIOS[k % len(SCENARIOS)], 6000 + k) for k in range(len(episodes), max(ns))]
            write_dataset(episodes_on_cell(cell, start, seeds, args.max_steps, capture=True)[1], more)
        episodes += read_episodes(open_dataset(more))
    if args.twin_labels:
        twin = offset_labels(None, work / "labels_twin", args.label_scenes, args.label_depth)
        res: dict[str, Any] = {"command": "python " + " ".join(sys.argv), "label_states": len(twin),
                               "labels": int(twin.labelled.sum()), "rows": []}
        for n in ns:
            critic = start if n == 0 else finetune(start, logged_removals(episodes[:n], "extended"), FinetuneConfig(
                epochs=args.epochs, lr=args.lr, anchor=args.anchor, seed=0))[0]
            rho = ranking(critic, twin)
            res["rows"].append({"N": n, "spearman": rho, "spearman_mean_all": float(np.mean(
                [v["all"] for v in rho.values() if v["all"] is not None]))})
        (out / "twin_labels.json").write_text(json.dumps(res, indent=2) + "\n")
        print(json.dumps(res))
        return
    test_seeds = [(SCENARIOS[k % len(SCENARIOS)], 7000 + k) for k in range(args.test)]
    rows = []
    for n in ns:
        if n == 0:
            critic, facts = start, {}
        else:
            data = logged_removals(episodes[:n], "extended")
            cfg = FinetuneConfig(epochs=args.epochs, lr=args.lr, anchor=args.anchor, seed=0)
            critic, _, facts = finetune(start, data, cfg)
        rho = ranking(critic, labels)
        print(f"N={n}: test episodes", file=sys.stderr)
        res, _ = episodes_on_cell(cell, critic, test_seeds, args.max_steps, capture=False)
        rows.append({"N": n, "removals_logged": facts.get("train_removals", 0) + facts.get("val_removals", 0),
                     "finetune": facts, "spearman": rho,
                     "spearman_mean_all": float(np.mean([v["all"] for v in rho.values() if v["all"] is not None])),
                     "test_removals_mean": float(np.mean([r.removals for r in res])),
                     "test_target_reached": sum(r.success for r in res), "test_episodes": len(res),
                     "test_failures": int(sum(sum(r.failures.values()) for r in res)),
                     "test_disturbance_m": float(np.mean([r.disturbance_m for r in res])),
                     "test": [{"scenario": r.scenario, "seed": r.scenario_seed, "removals": r.removals,
                               "success": r.success, "failures": r.failures, "disturbance_m": r.disturbance_m}
                              for r in res]})
    summary = {"command": "python " + " ".join(sys.argv), "cell": cell.to_json(), "ns": ns,
               "label_states": len(labels), "labels": int(labels.labelled.sum()),
               "collected_episodes": len(episodes), "wall_time_s": round(time.perf_counter() - t0, 1), "rows": rows}
    summary["collect"] = args.collect
    name = "loop.json" if args.collect == "in-process" else "loop_protocol.json"
    (out / name).write_text(json.dumps(summary, indent=2) + "\n")
    lines = ["N,spearman_mean_all,test_removals_mean,test_target_reached,test_failures,test_disturbance_m"]
    lines += [f"{r['N']},{r['spearman_mean_all']:.3f},{r['test_removals_mean']:.2f},{r['test_target_reached']},"
              f"{r['test_failures']},{r['test_disturbance_m']:.4f}" for r in rows]
    (out / ("curve.csv" if args.collect == "in-process" else "curve_protocol.csv")).write_text("\n".join(lines) + "\n")
    print(json.dumps(summary))


if __name__ == "__main__":
    main()

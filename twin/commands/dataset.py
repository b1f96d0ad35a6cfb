"""`clutternav dataset export|inspect|replay`: episodes as a LeRobot v3 dataset (`twin.dataset`).

* ``export RUN… --out DIR`` — the episodes recorded by one or more runs (each a dataset folder
  that ``demo --dataset`` / ``run --dataset`` wrote) into one dataset, episodes renumbered in
  order. A run without episode recordings (an evaluation folder, a Rerun file) is refused.
* ``inspect DIR`` — a summary per episode (cell, scenario, frames, removals, outcomes, size),
  after every check of `twin.dataset.reader` and a decode of the video; ``--rrd FILE`` writes
  the frames into a Rerun recording (colour, depth, joints, gripper over robot time).
* ``replay DIR --episode K`` — replays each removal of a twin episode from its sidecar and says
  whether the recorded outcome is reproduced (`twin.dataset.replay`).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

ACTIONS = ("export", "inspect", "replay")


def add_args(p: argparse.ArgumentParser) -> None:
    """Episodes as a LeRobot v3 dataset: export runs into one, inspect one, replay a twin episode."""
    from twin import args as types

    p.add_argument("action", choices=ACTIONS, help="export RUN… --out DIR | inspect DIR | replay DIR --episode K")
    p.add_argument("paths", nargs="+", help="export: the runs' dataset folders; inspect, replay: one dataset")
    p.add_argument("--out", default=None, help="export: the new dataset folder (must not exist)")
    p.add_argument("--episode", type=types.int_range(0), default=None,
                   help="replay: the episode index (default 0); inspect: only this episode")
    p.add_argument("--episodes", type=types.name_list(what="episode index"), default=None, metavar="K[,K]",
                   help="export: only these episodes (indices over the runs' episodes in order)")
    p.add_argument("--rrd", default=None, help="inspect: write the frames into this Rerun recording")
    p.add_argument("--json", action="store_true")


def _check(args: argparse.Namespace) -> None:
    from twin.errors import UsageError
    from twin.io import check_out_dir, check_writable

    if args.action == "export":
        if not args.out:
            raise UsageError("dataset export needs --out DIR (a new folder)")
        check_out_dir(args.out, new=True)
    elif len(args.paths) != 1:
        raise UsageError(f"dataset {args.action} takes one dataset folder, got {len(args.paths)}")
    if (args.out or args.episodes) and args.action != "export":
        raise UsageError("--out and --episodes belong to dataset export")
    if args.episode is not None and args.action == "export":
        raise UsageError("--episode belongs to dataset inspect and replay; export takes --episodes K[,K]")
    for k in args.episodes or ():
        if not k.isdigit():
            raise UsageError(f"--episodes: {k!r} is not an episode index (0, 1, ...)")
    if args.rrd:
        if args.action != "inspect":
            raise UsageError("--rrd belongs to dataset inspect")
        check_writable(args.rrd, ".rrd", what="--rrd")
    for path in args.paths:
        if Path(path).is_file():
            raise UsageError(f"{path} is a file; a run's episodes are a dataset folder (record them with --dataset DIR "
                             "on demo or run)")


def run(args: argparse.Namespace) -> dict[str, Any]:
    from twin.dataset.reader import open_dataset, read_episodes

    _check(args)
    opened = [open_dataset(p, "run" if args.action == "export" else "dataset") for p in args.paths]  # all checked first
    t0 = time.perf_counter()
    episodes = [e for ds in opened for e in read_episodes(ds)]
    if args.action == "export":
        return _export(args, episodes, t0)
    if args.action == "replay":
        return _replay(args, episodes)
    return _inspect(args, opened[0], episodes)


def _export(args: argparse.Namespace, episodes: list[Any], t0: float) -> dict[str, Any]:
    from twin.dataset.writer import write_dataset
    from twin.errors import UsageError

    if args.episodes:
        keep = [int(k) for k in args.episodes]
        if max(keep) >= len(episodes):
            raise UsageError(f"--episodes {max(keep)}: the runs hold episodes 0..{len(episodes) - 1}")
        episodes = [episodes[k] for k in keep]
    out = write_dataset(episodes, Path(args.out))
    out["seconds"] = round(time.perf_counter() - t0, 2)
    if not args.json:
        print(f"{out['episodes']} episodes, {out['frames']} frames, {out['removals']} removals -> {args.out} "
              f"({out['bytes'] / 1e6:.2f} MB, {out['seconds']:.1f} s)")
    return out


def summary(episodes: list[Any]) -> list[dict[str, Any]]:
    """One row per episode: what `inspect` prints."""
    rows = []
    for i, e in enumerate(episodes):
        rem = e.removals
        rows.append({"episode": i, "source": e.meta["source"], "scenario": e.meta["scenario"],
                     "seed": e.meta["scenario_seed"], "policy": e.meta.get("policy", ""), "frames": len(e.frames),
                     "robot_time_s": round(float(e.frames.sim_time[-1] - e.frames.sim_time[0]), 2),
                     "removals": len(rem), "successes": sum(r.success for r in rem),
                     "failures": sorted({r.reason for r in rem if not r.success}),
                     "D_total_m": round(sum(r.disturbance_m for r in rem), 4),
                     "target_reached": bool(e.meta["record"].get("success")), "sidecar": e.sidecar is not None})
    return rows


def breakdown(episodes: list[Any]) -> dict[str, dict[str, dict[str, float]]]:
    """Where the removals and their disturbance went, over ``episodes``: per removal outcome
    (``success``, ``slipped``, ``dropped``, ...) and per object kind (`twin.rl.episode.object_kind`),
    the removals, the successes, D_total summed (m) and the objects moved beyond 5 cm."""
    from twin.rl.episode import object_kind

    out: dict[str, dict[str, dict[str, float]]] = {"by_outcome": {}, "by_kind": {}}
    for e in episodes:
        for r in e.removals:
            for table, key in (("by_outcome", r.reason), ("by_kind", object_kind(r.object))):
                acc = out[table].setdefault(key, {"removals": 0, "successes": 0, "D_total_m": 0.0, "moved_far": 0})
                acc["removals"] += 1
                acc["successes"] += int(r.success)
                acc["D_total_m"] += float(r.disturbance_m)
                acc["moved_far"] += int(r.moved_far)
    for rows in out.values():
        for acc in rows.values():
            acc["D_total_m"] = round(acc["D_total_m"], 4)
    return {k: dict(sorted(v.items(), key=lambda kv: -kv[1]["D_total_m"])) for k, v in out.items()}


def _chosen(args: argparse.Namespace, episodes: list[Any]) -> int:
    """The ``--episode`` index (0 when not given), checked against the dataset."""
    from twin.errors import UsageError

    k = 0 if args.episode is None else int(args.episode)
    if k >= len(episodes):
        raise UsageError(f"--episode {k}: the dataset has episodes 0..{len(episodes) - 1}")
    return k


def _inspect(args: argparse.Namespace, ds: Any, episodes: list[Any]) -> dict[str, Any]:
    size = sum(p.stat().st_size for p in ds.root.rglob("*") if p.is_file())
    rows, n = summary(episodes), len(episodes)
    if args.episode is not None:  # one episode: its row, and only its frames in the recording
        k = _chosen(args, episodes)
        rows, episodes = rows[k:k + 1], episodes[k:k + 1]
    out = {"dataset": str(ds.root), "codebase_version": ds.info["codebase_version"], "fps": ds.info["fps"],
           "episodes": n, "frames": ds.info["total_frames"], "bytes": size,
           "bytes_per_episode": round(size / max(n, 1)), "per_episode": rows, **breakdown(episodes)}
    if args.rrd:
        from twin.dataset.rerun_view import write_rrd

        out["rrd"] = str(write_rrd(episodes, Path(args.rrd), ds.info["fps"]))
    if not args.json:
        print(f"{ds.root}: LeRobot {ds.info['codebase_version']}, {n} episodes, {out['frames']} frames at "
              f"{ds.info['fps']} fps, {size / 1e6:.2f} MB ({out['bytes_per_episode'] / 1e3:.0f} kB per episode)")
        for r in rows:
            fails = f", failed: {', '.join(r['failures'])}" if r["failures"] else ""
            print(f"  {r['episode']}: {r['source']} {r['scenario']} seed {r['seed']} {r['policy']}: {r['frames']} "
                  f"frames over {r['robot_time_s']} s, {r['successes']}/{r['removals']} removals{fails}, D_total "
                  f"{r['D_total_m'] * 100:.1f} cm, target {'reached' if r['target_reached'] else 'not reached'}"
                  f"{', replay sidecar' if r['sidecar'] else ''}")
        for table, what in (("by_outcome", "outcome"), ("by_kind", "object kind")):
            total = sum(a["D_total_m"] for a in out[table].values()) or 1.0
            print(f"  D_total by {what}: " + "; ".join(
                f"{k} {a['D_total_m'] * 100:.1f} cm ({a['D_total_m'] / total:.0%}) over {a['removals']} removals, "
                f"{a['successes']} out, {a['moved_far']} moved > 5 cm" for k, a in out[table].items()))
        if args.rrd:
            print(f"recording: {args.rrd}  (view: rerun {args.rrd})")
    return out


def _replay(args: argparse.Namespace, episodes: list[Any]) -> dict[str, Any]:
    from twin.dataset.replay import compare, replay_episode

    k = _chosen(args, episodes)
    ep = episodes[k]
    steps = []
    for k, (rec, got) in enumerate(zip(ep.removals, replay_episode(ep), strict=True)):
        diff = compare(rec, got)
        steps.append({"step": k, "object": rec.object, "recorded": rec.reason, "replayed": got["outcome"],
                      "reproduced": not diff, "differences": diff})
        if not args.json:
            print(f"  removal {k}: {rec.object} recorded {rec.reason}, replayed {got['outcome']}: "
                  f"{'reproduced' if not diff else '; '.join(diff)}")
    ok = all(s["reproduced"] for s in steps)
    if not args.json:
        print(f"episode {k}: {'every removal reproduced' if ok else 'NOT reproduced'}")
    return {"episode": k, "reproduced": ok, "steps": steps}

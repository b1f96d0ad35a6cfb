"""`clutternav figures`: the paper's Figs. 7–9 (per-step |G|, Q, S bar charts) of one episode as PNG.

The input is a recording with a decision view (``clutternav demo``'s ``runs/demo.rrd``) or an
episode as JSON with its steps (``clutternav demo --json`` or ``clutternav run --json``, saved to
a file). Both give the same `twin.viz.DecisionStep` list, so a figure and the recording's
decision view always show the same numbers. Writes ``fig7_influence_G.png``,
``fig8_removability_Q.png`` and ``fig9_score_S.png`` into ``--out`` (atomically).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def add_args(p: argparse.ArgumentParser) -> None:
    """Write the paper's Figs. 7-9 (|G|, Q, S per step) of an episode (.rrd or .json) as PNG."""
    p.add_argument("episode", help="RUN.rrd (a demo recording) or EPISODE.json (demo/run --json output)")
    p.add_argument("--out", required=True, help="folder for the three PNG files (created if missing)")
    p.add_argument("--json", action="store_true", help="print the written files as JSON")


def load_steps(path: Path) -> tuple[list[Any], str]:
    """The decision steps of the episode at ``path`` and a title for the figures."""
    from twin.errors import UsageError
    from twin.viz.decision import DecisionStep

    if not path.is_file():
        raise UsageError(f"no file {path}")
    if path.suffix == ".rrd":
        from twin.viz import read_recording

        steps = read_recording(path, complete=True).decision_steps()  # truncated: refused
        if not steps:
            raise UsageError(f"{path} holds no decision records (/decision/record); record one with `clutternav demo`")
        return steps, path.stem
    if path.suffix != ".json":
        raise UsageError(f"episode file {path} must end in .rrd or .json")
    from twin.schema import read_json

    data = read_json(path)  # UTF-8, JSON, nesting bounded: one line naming the file otherwise
    records = data.get("steps") if isinstance(data, dict) else None
    if not isinstance(records, list) or not records:
        raise UsageError(f"{path} has no 'steps' list; save `clutternav demo --json` or `clutternav run --json`")
    checked = [DecisionStep.check_record(r, f"{path} step {k}") for k, r in enumerate(records)]
    try:
        out = [DecisionStep.from_record(k, r) for k, r in enumerate(checked)]
    except UsageError as exc:  # a step without scores, a choice without them: name the file too
        raise UsageError(f"{path}: {exc}") from None
    title = f"{data.get('scenario', '')} seed {data.get('scenario_seed', data.get('seed', ''))}".strip()
    return out, title


def run(args: argparse.Namespace) -> dict[str, Any]:
    from twin.io import atomic_files, check_out_dir
    from twin.viz.figures import write_figures

    check_out_dir(args.out)  # an empty name, a file in its place, no room: before reading anything
    steps, title = load_steps(Path(args.episode))
    out = Path(args.out)
    existed = out.exists()
    try:  # the three PNGs as one set: staged, moved only when all are written (a full disk leaves none)
        with atomic_files(out) as stage:
            staged = write_figures(steps, stage, title)
    except BaseException:
        if not existed and out.is_dir() and not any(out.iterdir()):
            out.rmdir()  # the folder this run made, empty again
        raise
    files = {k: out / p.name for k, p in staged.items()}
    if not args.json:
        print(f"{len(steps)} steps -> " + ", ".join(str(p) for p in files.values()))
    return {"steps": len(steps), "figures": {k: str(p) for k, p in files.items()}}

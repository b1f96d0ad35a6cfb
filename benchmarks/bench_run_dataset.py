"""`clutternav run --dataset` on the emulated cell: dataset size per episode and the export's overhead.

    python benchmarks/bench_run_dataset.py [--steps 1] [--factor 2.5] [--source truth] [--json]

Runs the same episode (pyramid seed 0, the geometric policy, ``--steps`` removals) twice through
the real drivers (ur_rtde, pymodbus) against a fresh `clutternav emulate` on a loopback address
each time: once plain, once with ``--dataset``. Prints the dataset's bytes per episode and per
frame, the frames' count, the capture's own time (the robot-side reads at 2 fps and the images
held per observation: ``capture_s``), the final write (``write_s``: Parquet, MP4, metadata) and
both runs' wall times (their difference is mostly the machine's noise: the episode's pace is
the emulator's). The machine's load average is printed with the numbers.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def _episode(argv: list[str], factor: float) -> tuple[dict[str, Any], float]:
    from loopback import free_port, fresh_host

    from hardware.emulate.twin_server import TwinServerConfig, TwinServerProcess
    from twin.cli import main

    host = fresh_host()
    modbus, state = free_port(host), free_port(host)
    cfg = TwinServerConfig("pyramid", 0, host=host, modbus_port=modbus, state_port=state, realtime_factor=factor)
    with TwinServerProcess(cfg):
        buf = io.StringIO()
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(buf):
            code = main(["run", "--robot", host, "--gripper", host, "--gripper-port", str(modbus), "--state-port",
                         str(state), "--camera", "twin", "--policy", "geometric", "--json", *argv])
        wall = time.perf_counter() - t0
    if code != 0:
        raise SystemExit(f"run failed (exit {code})")
    return json.loads(buf.getvalue()), wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1)
    ap.add_argument("--factor", type=float, default=2.5, help="the emulator's realtime factor")
    ap.add_argument("--source", choices=("truth", "perception"), default="truth")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    common = ["--max-steps", str(args.steps), "--source", args.source]
    load0 = os.getloadavg()
    plain, wall_plain = _episode(common, args.factor)
    with tempfile.TemporaryDirectory() as tmp:
        rec, wall_ds = _episode([*common, "--dataset", str(Path(tmp) / "ds")], args.factor)
    d = rec["dataset"]
    out = {"steps": args.steps, "source": args.source, "realtime_factor": args.factor, "frames": d["frames"],
           "bytes_per_episode": d["bytes"], "bytes_per_frame": round(d["bytes"] / d["frames"]),
           "capture_s": d["capture_s"], "write_s": d["write_s"], "wall_plain_s": round(wall_plain, 2),
           "wall_dataset_s": round(wall_ds, 2), "removals": [plain["removals"], rec["removals"]],
           "loadavg_1min": [round(load0[0], 2), round(os.getloadavg()[0], 2)], "cpus": os.cpu_count()}
    if args.json:
        print(json.dumps(out))
        return
    print(f"emulated episode ({args.steps} removal(s), {args.source}, emulator at {args.factor}x): "
          f"{d['frames']} frames, {d['bytes'] / 1e3:.0f} kB per episode "
          f"({out['bytes_per_frame'] / 1e3:.2f} kB per frame)")
    print(f"export overhead: capture {d['capture_s'] * 1000:.0f} ms of reads over the episode, write "
          f"{d['write_s'] * 1000:.0f} ms; wall {wall_plain:.1f} s plain vs {wall_ds:.1f} s with --dataset")
    print(f"load average (1 min) {out['loadavg_1min'][0]} -> {out['loadavg_1min'][1]} on {out['cpus']} CPUs")


if __name__ == "__main__":
    main()

"""The emulated controller's RTDE state stream over a whole emulated episode: its largest gap.

A real UR controller streams its state at 500 Hz whatever it is doing; `URArm` declares the link
lost after ``stale_s`` (0.5 s) without a new state. This benchmark serves the twin as hardware
(`hardware.emulate.twin_server.TwinServerProcess`, pyramid seed 0, real time), records the stream
with a plain ur_rtde receive client at 500 Hz (ur_rtde's own file recording: every package's
controller ``timestamp``) while `clutternav run --camera twin` runs an episode in a child
process, and reports, over the whole episode:

* ``max_gap_ms``: the largest step between consecutive *distinct* controller timestamps — how
  long the controller's clock stood still (the time the state sampler could not publish),
* ``p999_gap_ms``, ``median_gap_ms``, and the distinct states per second,
* the episode's exit code and its outcome (a lost link shows as exit code 2),
* ``sample_us`` / ``publish_us``: the CPU cost (µs, this process, not the loaded episode) of
  one state sample of the controller (`URControllerEmulator._sample`) and of the twin arm's
  per-step published state (`TwinArm._sample`, where the code has one) — what the emulator spends
  on streaming; ``--costs-only`` measures these alone.

Usage: ``python benchmarks/bench_rtde_gap.py [--steps 2] [--source truth|perception] [--costs-only] [--json]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from twin.stdout import print_record


def gaps_ms(timestamps: np.ndarray) -> np.ndarray:
    """Steps (ms) between consecutive distinct controller timestamps (s), in stream order."""
    t = np.asarray(timestamps, float)
    keep = np.concatenate([[True], np.diff(t) != 0]) if len(t) else np.zeros(0, bool)
    return np.diff(t[keep]) * 1e3


def costs(n: int = 2000) -> dict[str, float | None]:
    """µs per controller state sample and per published arm state, on a pyramid twin server
    (built, not started)."""
    from hardware.emulate.loopback import free_loopback_host, free_port
    from hardware.emulate.twin_server import TwinServer, TwinServerConfig

    host = free_loopback_host()
    server = TwinServer(TwinServerConfig("pyramid", 0, host=host, modbus_port=free_port(host),
                                         state_port=free_port(host)))
    ctrl, arm = server.controller, server.arm
    out: dict[str, float | None] = {}
    for name, call in (("sample_us", ctrl._sample), ("publish_us", getattr(arm, "_sample", None))):
        if call is None:
            out[name] = None
            continue
        call()
        t0 = time.perf_counter()
        for _ in range(n):
            call()
        out[name] = (time.perf_counter() - t0) / n * 1e6
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2, help="episode steps (--max-steps of clutternav run)")
    parser.add_argument("--source", choices=("truth", "perception"), default="truth")
    parser.add_argument("--factor", type=float, default=1.0, help="the emulator's real-time factor")
    parser.add_argument("--costs-only", action="store_true", help="only the streaming costs (no episode)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    if args.costs_only:
        c = costs()
        print(json.dumps(c, indent=2) if args.json else
              f"controller state sample {c['sample_us']:.1f} us; published arm state "
              + ("none" if c["publish_us"] is None else f"{c['publish_us']:.1f} us per physics step"))
        return
    from hardware.emulate.loopback import free_loopback_host, free_port
    from hardware.emulate.twin_server import TwinServerConfig, TwinServerProcess

    host = free_loopback_host()
    modbus, state = free_port(host), free_port(host)
    cfg = TwinServerConfig("pyramid", 0, host=host, modbus_port=modbus, state_port=state, realtime_factor=args.factor)
    stdout = os.dup(1)
    os.dup2(2, 1)  # ur_rtde prints to stdout from C++: keep stdout for the results
    out: dict[str, object] = {"host": host, "requested_hz": 500.0, "source": args.source, "steps": args.steps}
    try:
        with TwinServerProcess(cfg), tempfile.TemporaryDirectory() as tmp:
            import rtde_receive

            csv = Path(tmp) / "stream.csv"
            r = rtde_receive.RTDEReceiveInterface(host, 500.0)
            assert r.startFileRecording(str(csv), ["timestamp"])
            t0 = time.perf_counter()
            cmd = [sys.executable, "-m", "twin.cli", "run", "--robot", host, "--gripper", host, "--gripper-port",
                   str(modbus), "--state-port", str(state), "--camera", "twin", "--source", args.source,
                   "--policy", "geometric", "--max-steps", str(args.steps), "--json"]
            proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
            out["episode_wall_s"] = time.perf_counter() - t0
            r.stopFileRecording()
            r.disconnect()
            stamps = np.loadtxt(csv, delimiter=",", skiprows=1, usecols=0, ndmin=1)
    finally:
        os.dup2(stdout, 1)
        os.close(stdout)
    g = gaps_ms(stamps)
    out["exit_code"] = proc.returncode
    out["error"] = proc.stderr.strip().splitlines()[-1] if proc.returncode else ""
    if proc.returncode == 0:
        res = json.loads(proc.stdout)
        out["outcomes"] = [s["outcome"]["outcome"] for s in res["steps"]]
    span = float(stamps[-1] - stamps[0]) if len(stamps) > 1 else 0.0
    out.update({"packages": len(stamps), "distinct_states_per_s": (len(g) + 1) / span if span else 0.0,
                "max_gap_ms": float(g.max()) if len(g) else None,
                "p999_gap_ms": float(np.percentile(g, 99.9)) if len(g) else None,
                "median_gap_ms": float(np.median(g)) if len(g) else None,
                "gaps_over_10ms": int(np.sum(g > 10.0))})
    if args.json:
        print_record(out, indent=2)
        return
    print(f"episode ({args.source}, {args.steps} steps): exit {out['exit_code']} {out.get('outcomes', out['error'])}, "
          f"{out['episode_wall_s']:.1f} s wall")
    print(f"RTDE stream: {out['packages']} packages, {out['distinct_states_per_s']:.0f} distinct states/s "
          f"(500 requested); largest gap {out['max_gap_ms']:.1f} ms, p99.9 {out['p999_gap_ms']:.1f} ms, "
          f"median {out['median_gap_ms']:.2f} ms, {out['gaps_over_10ms']} gaps over 10 ms")


if __name__ == "__main__":
    main()

"""Benchmark the UR controller emulator through the unmodified ur_rtde clients.

Measures
* moveL round trip: a synchronous ``moveL`` to the current pose (zero length, so the motion
  itself is one 2 ms controller tick) — command registers out, script handshake
  (ready → command → done → clear), state back; the same through `URArm.move_l`
  (async send + Python-side polling);
* RTDE state stream rate: packages/s the emulator sent on each connection (server count)
  and distinct timestamps/s the receive client saw, with 500 Hz requested.

Usage: ``python benchmarks/bench_rtde.py [--host 127.0.33.1] [--n 50] [--json]``
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from twin.stdout import print_record


def _stats(samples_s: list[float]) -> dict[str, float]:
    ms = np.array(samples_s) * 1e3
    return {"median_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95)),
            "max_ms": float(ms.max()), "n": len(ms)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--host", default="127.0.33.1")
    parser.add_argument("--n", type=int, default=50, help="moveL round trips to time")
    parser.add_argument("--rate-window", type=float, default=2.0, help="s to count packages")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    stdout = os.dup(1)
    os.dup2(2, 1)  # ur_rtde prints to stdout from C++: keep stdout for the results
    try:
        out = _measure(args)
    finally:
        os.dup2(stdout, 1)
        os.close(stdout)
    _report(out, args.json)


def _measure(args: argparse.Namespace) -> dict[str, object]:
    import rtde_control
    import rtde_receive

    from hardware.drivers.ur_arm import URArm, URArmConfig
    from hardware.emulate.ur_controller import ControllerConfig, EmulatorProcess

    out: dict[str, object] = {"host": args.host, "requested_hz": 500.0}
    with EmulatorProcess(ControllerConfig(host=args.host)) as emu:
        t0 = time.perf_counter()
        c = rtde_control.RTDEControlInterface(args.host)
        r = rtde_receive.RTDEReceiveInterface(args.host)
        out["connect_s"] = time.perf_counter() - t0

        pose = r.getActualTCPPose()
        trips = []
        for _ in range(args.n):
            t = time.perf_counter()
            assert c.moveL(pose, 0.25, 1.2)
            trips.append(time.perf_counter() - t)
        out["moveL_round_trip"] = _stats(trips)

        before = emu.info()["stream_packages"]
        seen, last, t_end = 0, r.getTimestamp(), time.perf_counter() + args.rate_window
        while time.perf_counter() < t_end:
            stamp = r.getTimestamp()
            if stamp != last:
                seen, last = seen + 1, stamp
            time.sleep(0.0002)
        after = emu.info()["stream_packages"]
        out["stream_hz_server"] = [(b - a) / args.rate_window for a, b in zip(before, after, strict=True)]
        out["stream_hz_client_seen"] = seen / args.rate_window
        c.stopScript()
        c.disconnect()
        r.disconnect()

        with URArm(URArmConfig(host=args.host)) as arm:
            pose_a = arm.actual_tcp_pose()
            trips = []
            for _ in range(args.n):
                t = time.perf_counter()
                assert arm.move_l(pose_a, 0.25, 1.2).ok
                trips.append(time.perf_counter() - t)
            out["urarm_move_l_round_trip"] = _stats(trips)
    return out


def _report(out: dict[str, object], as_json: bool) -> None:
    if as_json:
        print_record(out, indent=2)
        return
    m, a = out["moveL_round_trip"], out["urarm_move_l_round_trip"]
    assert isinstance(m, dict) and isinstance(a, dict)
    print(f"connect (control + receive): {out['connect_s']:.3f} s")
    print(f"ur_rtde moveL round trip:  median {m['median_ms']:.2f} ms, "
          f"p95 {m['p95_ms']:.2f} ms, max {m['max_ms']:.2f} ms (n={m['n']})")
    print(f"URArm.move_l round trip:   median {a['median_ms']:.2f} ms, "
          f"p95 {a['p95_ms']:.2f} ms, max {a['max_ms']:.2f} ms (n={a['n']})")
    rates = ", ".join(f"{x:.0f}" for x in out["stream_hz_server"])  # type: ignore[attr-defined]
    print(f"RTDE stream (500 Hz asked): server sent {rates} Hz per connection; "
          f"receive client saw {out['stream_hz_client_seen']:.0f} distinct states/s")


if __name__ == "__main__":
    main()

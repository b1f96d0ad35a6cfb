"""Benchmark the hardware path against the twin served as hardware (`hardware.emulate.twin_server`).

Measures, with the real ur_rtde and pymodbus clients on loopback:
* moveL round trip through `URArm.move_l` on the twin's arm: a 1 cm line at 0.1 m/s (UR
  trapezoid ≈ 0.18 s of robot time), wall time from call to return, and the overhead over the
  trapezoid (controller planning + settling + script handshake + polling);
* gripper command → status: `Robotiq3F` writes a new position request (FC16), then polls
  (FC04) until the status echoes it; and a full close on nothing (`move(wait=True)`);
* RTDE state stream rate: distinct timestamps per second seen by `RTDEReceiveInterface` at
  500 Hz requested, while the twin's physics runs;
* tracking error of an emulated episode: `clutternav run --camera twin --max-steps 1`.

Usage: ``python benchmarks/bench_hardware.py [--host 127.0.35.1] [--n 10] [--factor 1] [--json]``
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import socket
import time

import numpy as np

from twin.stdout import print_record


def _stats(samples_s: list[float]) -> dict[str, float]:
    ms = np.array(samples_s) * 1e3
    return {"median_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95)), "max_ms": float(ms.max()),
            "n": len(ms)}


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--host", default="127.0.35.1")
    parser.add_argument("--n", type=int, default=10)
    parser.add_argument("--factor", type=float, default=1.0, help="the emulator's real-time factor")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    from hardware.drivers.robotiq3f import Robotiq3F, Robotiq3FConfig
    from hardware.drivers.ur_arm import URArm, URArmConfig
    from hardware.emulate.twin_server import TwinServerConfig, TwinServerProcess
    from twin.cli import main as cli
    from twin.robot.interface import MotionStatus

    modbus, state = _port(), _port()
    cfg = TwinServerConfig("pyramid", 0, host=args.host, modbus_port=modbus, state_port=state,
                           realtime_factor=args.factor)
    stdout = os.dup(1)
    os.dup2(2, 1)  # ur_rtde prints to stdout from C++: keep stdout for the results
    out: dict[str, object] = {"realtime_factor": args.factor}
    try:
        with TwinServerProcess(cfg) as srv:
            import rtde_receive

            with URArm(URArmConfig(host=args.host, tcp_offset=(0, 0, 0.2185, 0, 0, 0), position_tol=0.005)) as arm:
                p0 = arm.actual_tcp_pose()
                walls = []
                for k in range(args.n):
                    goal = p0.copy()
                    goal[0] += 0.01 if k % 2 == 0 else 0.0
                    t0 = time.perf_counter()
                    assert arm.move_l(goal, 0.1, 1.2).ok
                    walls.append(time.perf_counter() - t0)
                trapezoid = 0.01 / 0.1 + 0.1 / 1.2
                out["move_l_1cm"] = {**_stats(walls), "trapezoid_ms": trapezoid * 1e3 / args.factor,
                                     "overhead_median_ms": float(np.median(walls) - trapezoid / args.factor) * 1e3}
            r = rtde_receive.RTDEReceiveInterface(args.host, 500.0)
            stamps, t_end = set(), time.perf_counter() + 2.0
            while time.perf_counter() < t_end:
                stamps.add(r.getTimestamp())
                time.sleep(0.0005)
            r.disconnect()
            out["rtde_stream_hz"] = len(stamps) / 2.0
            with Robotiq3F(Robotiq3FConfig(args.host, modbus)) as g:
                g.activate()
                echo, close = [], []
                for k in range(args.n):
                    p = 40 + 10 * (k % 2)
                    t0 = time.perf_counter()
                    g.move(p, 255, 50, wait=False)
                    while g.status().position_request[0] != p:
                        pass
                    echo.append(time.perf_counter() - t0)
                for _ in range(min(args.n, 5)):
                    g.move(0, 255, 50, wait=True)
                    t0 = time.perf_counter()
                    st = g.move(255, 255, 50, wait=True)
                    assert st.motion != MotionStatus.MOVING
                    close.append(time.perf_counter() - t0)
                g.move(0, 255, 50, wait=True)
                out["gripper_command_to_status_echo"] = _stats(echo)
                out["gripper_full_close"] = _stats(close)
            buf = io.StringIO()
            with contextlib.redirect_stdout(buf):
                code = cli(["run", "--robot", args.host, "--gripper", args.host, "--gripper-port", str(modbus),
                            "--state-port", str(state), "--camera", "twin", "--policy", "geometric",
                            "--max-steps", "1", "--json"])
            if code == 0:
                res = json.loads(buf.getvalue())
                out["episode"] = {"outcome": res["steps"][0]["outcome"]["outcome"], "wall_s": res["wall_time_s"],
                                  **{k: v for k, v in res["tracking"].items() if k != "gripper_disagreements"},
                                  "gripper_disagreements": len(res["tracking"]["gripper_disagreements"])}
            out["stream_packages"] = srv.info()["stream_packages"]
    finally:
        os.dup2(stdout, 1)
    if args.json:
        print_record(out, indent=2)
        return
    m = out["move_l_1cm"]
    print(f"real-time factor {args.factor}")
    print(f"moveL 1 cm (URArm -> twin): median {m['median_ms']:.0f} ms, p95 {m['p95_ms']:.0f} ms "  # type: ignore[index]
          f"(trapezoid {m['trapezoid_ms']:.0f} ms, overhead {m['overhead_median_ms']:.0f} ms)")  # type: ignore[index]
    print(f"RTDE stream: {out['rtde_stream_hz']:.0f} Hz distinct states (500 requested)")
    e, c = out["gripper_command_to_status_echo"], out["gripper_full_close"]
    print(f"gripper command -> status echo: median {e['median_ms']:.1f} ms, p95 {e['p95_ms']:.1f} ms")  # type: ignore[index]
    print(f"gripper full close on nothing: median {c['median_ms']:.0f} ms")  # type: ignore[index]
    if "episode" in out:
        ep = out["episode"]
        print(f"episode (1 pick): {ep['outcome']}, joint RMS {ep['joint_rms_rad']:.4f} rad, "  # type: ignore[index]
              f"TCP RMS {ep['tcp_rms_mm']:.2f} mm (max {ep['tcp_max_mm']:.1f}), onset lag "  # type: ignore[index]
              f"{ep['onset_lag_mean_s'] * 1e3:.0f} ms, gripper disagreements {ep['gripper_disagreements']}")  # type: ignore[index]


if __name__ == "__main__":
    main()

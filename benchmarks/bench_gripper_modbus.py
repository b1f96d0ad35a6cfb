"""Gripper latency through the Modbus emulator: `Robotiq3F` (pymodbus client) against
`ModbusGripperServer` + `KinematicGripperEmulator` on 127.0.0.1.

Measured, each over ``--n`` samples (ms, median and p95):
    * ``status_read``: one FC04 read of the 8 status registers, decoded;
    * ``command_write``: one FC16 write of a go-to request (``move(..., wait=False)`` minus its
      trailing status read is not separable, so this is the raw FC16 round trip);
    * ``command_to_status``: from issuing ``move(p, wait=False)`` until a status read echoes
      the new request (gPRA = p) — includes the emulator's 100 Hz register refresh, as on the
      device; commands are issued at a random phase of that refresh (seeded), so expect about
      5 ms median (0-10 ms) on top of two round trips.

    python benchmarks/bench_gripper_modbus.py [--n 300] [--json]
"""

from __future__ import annotations

import argparse
import socket
import sys
import time

import numpy as np

from hardware.drivers.robotiq3f import Robotiq3F, Robotiq3FConfig
from hardware.drivers.robotiq_registers import RobotiqRequest, encode_request
from hardware.emulate.kinematic_gripper import KinematicGripperConfig, KinematicGripperEmulator
from hardware.emulate.modbus_gripper import ModbusGripperServer
from twin.stdout import print_record


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _summary(samples_s: list[float]) -> dict[str, float]:
    ms = np.asarray(samples_s) * 1e3
    return {
        "median_ms": round(float(np.median(ms)), 3),
        "p95_ms": round(float(np.percentile(ms, 95)), 3),
        "max_ms": round(float(ms.max()), 3),
        "n": len(ms),
    }


def run(n: int) -> dict[str, dict[str, float]]:
    emu = KinematicGripperEmulator(KinematicGripperConfig(activation_s=0.1, mode_change_s=0.05))
    with ModbusGripperServer(emu, port=_free_port()) as server:
        g = Robotiq3F(Robotiq3FConfig("127.0.0.1", server.port, timeout_s=1.0))
        g.connect()
        g.activate()
        g.set_mode("pinch")
        client = g._client  # the driver's own pymodbus client, for the raw FC16 timing
        reads, writes, cmd = [], [], []
        for _ in range(n):
            t0 = time.perf_counter()
            g.status()
            reads.append(time.perf_counter() - t0)
        regs = encode_request(RobotiqRequest.command(50, 255, 100))
        for _ in range(n):
            t0 = time.perf_counter()
            client.write_registers(0, regs, device_id=2)
            writes.append(time.perf_counter() - t0)
        rng = np.random.default_rng(0)  # random phase against the 100 Hz refresh
        for i in range(n):
            p = 100 + i % 2
            time.sleep(float(rng.uniform(0.0, 0.01)))
            t0 = time.perf_counter()
            st = g.move(p, wait=False)
            while st.position_request[0] != p:
                st = g.status()
            cmd.append(time.perf_counter() - t0)
        g.close()
    return {
        "status_read": _summary(reads),
        "command_write": _summary(writes),
        "command_to_status": _summary(cmd),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--n", type=int, default=300, help="samples per measurement (default 300)")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    args = ap.parse_args(argv)
    if not 10 <= args.n <= 100_000:
        print("error: --n must be in 10..100000", file=sys.stderr)
        return 2
    res = run(args.n)
    if args.json:
        print_record(res, indent=2)
    else:
        for name, s in res.items():
            print(f"{name:18s} median {s['median_ms']:7.3f} ms   p95 {s['p95_ms']:7.3f} ms"
                  f"   max {s['max_ms']:7.3f} ms   (n={s['n']})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""`clutternav emulate`: serve a seeded twin as a UR5e controller + Robotiq 3F until Ctrl-C."""

from __future__ import annotations

import argparse
import time
from typing import Any


def add_ports(p: argparse.ArgumentParser) -> None:
    from twin.args import port

    p.add_argument("--rtde-port", type=port, default=30004)
    p.add_argument("--dashboard-port", type=port, default=29999)
    p.add_argument("--script-port", type=port, default=30003)
    p.add_argument("--modbus-port", type=port, default=502)
    p.add_argument("--state-port", type=port, default=30100, help="the twin's world-state service (--camera twin)")


def add_args(p: argparse.ArgumentParser) -> None:
    """Serve the twin over RTDE/dashboard/script (UR) and Modbus TCP (Robotiq 3F)."""
    from twin import args as types
    from twin.sim.scenarios import SCENARIOS

    p.add_argument("--host", type=types.non_empty, default="127.0.0.1",
                   help="address to listen on (a 127.x.y.z address per twin)")
    p.add_argument("--scenario", default="pyramid", help=f"one of: {', '.join(SCENARIOS)}")
    p.add_argument("--seed", type=types.seed, default=0)
    p.add_argument("--objects", type=int, default=None)
    p.add_argument("--realtime-factor", type=types.float_range(0.1, 10), default=1.0,
                   help="sim seconds per wall second (0.1..10)")
    add_ports(p)
    p.add_argument("--servo-latency", type=types.float_range(0, 0.5, unit="s"), default=None,
                   help="inject a command latency (s) into the emulated arm (known truth for `replay`)")
    p.add_argument("--servo-bandwidth", type=types.float_list(6, 0.1, 200, unit="Hz"), default=None,
                   help="inject first-order joint servos: six bandwidths in Hz, comma-separated")
    p.add_argument("--physics-offsets", type=types.seed, default=None, metavar="SEED",
                   help="serve the offset cell (twin.sim.offsets: slipperier, heavier objects, a weaker grip; "
                        "per-object factors drawn from SEED) instead of the twin's own physics")
    from twin.sim.offsets import CELLS

    p.add_argument("--offset-cell", choices=tuple(CELLS), default=None,
                   help="which offset cell --physics-offsets serves (twin.sim.offsets.CELLS: mild, the default; "
                        "harsh: dense objects in a weak pinch of worn pads); needs --physics-offsets")
    p.add_argument("--duration", type=types.float_range(0, lo_open=True, unit="s"), default=None,
                   help="serve this many seconds, then exit (default: until Ctrl-C)")
    p.add_argument("--json", action="store_true")


def _servo(args: argparse.Namespace) -> Any:
    from twin.robot.servo import ServoParams

    if args.servo_latency is None and args.servo_bandwidth is None:
        return None
    return ServoParams(args.servo_latency or 0.0, args.servo_bandwidth)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from hardware.emulate.twin_server import TwinServer, TwinServerConfig
    from twin.errors import UsageError
    from twin.sim.scenarios import SCENARIOS

    if args.scenario not in SCENARIOS:
        raise UsageError(f"unknown scenario {args.scenario!r}; allowed: {', '.join(SCENARIOS)}")
    if args.offset_cell is not None and args.physics_offsets is None:
        raise UsageError(f"--offset-cell {args.offset_cell} needs --physics-offsets SEED (the per-object draws); "
                         "without it the twin's own physics is served")
    cfg = TwinServerConfig(args.scenario, args.seed, args.objects, args.host, args.rtde_port, args.dashboard_port,
                           args.script_port, args.modbus_port, args.state_port, args.realtime_factor,
                           servo=_servo(args), physics=_physics(args))
    server = TwinServer(cfg).start()
    t0 = time.perf_counter()
    served = {"host": cfg.host, "ports": cfg.ports(), "scenario": cfg.scenario, "seed": cfg.seed,
              "objects": len(server.scene.object_names), "target": server.rig.scenario.target,
              "realtime_factor": cfg.realtime_factor,
              "physics": {"cell": args.offset_cell or "mild", **cfg.physics.to_json()} if cfg.physics else "twin"}
    if not args.json:
        p = cfg.ports()
        print(f"twin {cfg.scenario} seed {cfg.seed} ({served['objects']} objects, target {served['target']}) at "
              f"{cfg.realtime_factor:g}x real time on {cfg.host}:")
        print(f"  UR controller: RTDE {p['rtde']}, dashboard {p['dashboard']}, script {p['script']}")
        print(f"  Robotiq 3F:    Modbus TCP {p['modbus']}")
        print(f"  world state:   {p['state']} (for `clutternav run --camera twin`)")
        if cfg.physics is not None:
            f = cfg.physics
            print(f"  physics:       offset cell {args.offset_cell or 'mild'} seed {f.seed} (objects' friction "
                  f"x{f.friction:g}, mass x{f.mass:g}, pads' friction x{f.pad_friction:g}, "
                  f"grip force x{f.grip_force:g}, +-{f.jitter * 100:g} % per object)")
        print(f"serving {args.duration:g} s." if args.duration is not None else "Ctrl-C to stop.", flush=True)
    try:
        while args.duration is None or time.perf_counter() - t0 < args.duration:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        info = server.info()
        server.close()
    served.update(sim_time_s=round(info["sim_time"], 3), present=len(info["present"]), binned=info["binned"])
    return served


def _physics(args: argparse.Namespace) -> Any:
    if args.physics_offsets is None:
        return None
    from twin.sim.offsets import offset_cell

    return offset_cell(args.offset_cell or "mild", args.physics_offsets)

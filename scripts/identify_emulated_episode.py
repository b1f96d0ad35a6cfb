"""Tracking error of an emulated episode before and after identification (numbers for the docs).

0. The same with nothing injected: the twin's own servo chain, fitted (`twin.robot.servo.TWIN_NOMINAL`).
1. `clutternav emulate`-equivalent twin server on 127.0.38.5 with an injected robot servo
   (latency 30 ms, bandwidth 8, 8, 8, 10, 10, 10 Hz); `clutternav run --max-steps 1 --rtde-log`:
   the twin predicts without a servo model -> tracking error "before".
2. `clutternav replay` on that ur_rtde recording -> fitted parameters (--robot-params).
3. A fresh server, the same episode with `--robot-params` (the twin adds `twin.robot.servo.residual` of
   the fitted chain over its own) -> tracking error "after".
Usage: python scripts/identify_emulated_episode.py [OUT_DIR]  (prints one JSON object)"""

from __future__ import annotations

import contextlib
import io
import json
import socket
import sys
from pathlib import Path

HOST = "127.0.38.5"
LATENCY, BANDWIDTH = 0.03, (8.0, 8.0, 8.0, 10.0, 10.0, 10.0)


def _port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])


def _cli(args: list[str]) -> dict:
    from twin.cli import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(args)
    if code != 0:
        raise SystemExit(f"clutternav {args[0]} failed ({code})")
    return dict(json.loads(buf.getvalue()))


def _episode(out: Path, extra: list[str], inject: bool = True) -> dict:
    from hardware.emulate.twin_server import TwinServerConfig, TwinServerProcess
    from twin.robot.servo import ServoParams

    modbus, state = _port(), _port()
    cfg = TwinServerConfig("pyramid", 0, host=HOST, modbus_port=modbus, state_port=state, realtime_factor=1.0,
                           servo=ServoParams(LATENCY, BANDWIDTH) if inject else None)
    with TwinServerProcess(cfg):
        return _cli(["run", "--robot", HOST, "--gripper", HOST, "--gripper-port", str(modbus), "--state-port",
                     str(state), "--camera", "twin", "--policy", "geometric", "--max-steps", "1", "--json", *extra])


def main() -> None:
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "runs/identify")
    out.mkdir(parents=True, exist_ok=True)
    log, params = out / "episode_rtde.csv", out / "robot_params.json"
    _episode(out, ["--rtde-log", str(out / "nominal_rtde.csv")], inject=False)
    nominal = _cli(["replay", str(out / "nominal_rtde.csv"), "--json"])["fitted"]  # the twin's own servo chain
    before = _episode(out, ["--rtde-log", str(log)])
    rep = _cli(["replay", str(log), "--robot-params", str(params), "--json"])
    after = _episode(out, ["--robot-params", str(params)])
    keys = ("joint_rms_rad", "tcp_rms_mm", "motions")
    print(json.dumps({"injected": {"latency_s": LATENCY, "bandwidth_hz": BANDWIDTH}, "twin_nominal": nominal,
                      "fitted": rep["fitted"],
                      "replay_rms_rad": {"before": rep["before"]["rms_rad"], "after": rep["after"]["rms_rad"]},
                      "episode_tracking_before": {k: before["tracking"][k] for k in keys},
                      "episode_tracking_after": {k: after["tracking"][k] for k in keys},
                      "outcomes": [before["steps"][0]["outcome"]["outcome"], after["steps"][0]["outcome"]["outcome"]]},
                     indent=2))


if __name__ == "__main__":
    main()

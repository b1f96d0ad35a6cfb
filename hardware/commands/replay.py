"""`clutternav replay`: a recorded run's joints replayed through the twin's servo model; fit it.

Input: ur_rtde's own file recording (`RTDEReceiveInterface.startFileRecording` with ``timestamp``,
``target_q``, ``actual_q``), or the ``.rrd`` of `clutternav run` (which carries that same controller
stream, `hardware.episode.identify.read_rrd_joints`). Report (rad): the tracking error of the
nominal twin (which follows its target exactly) per joint and per motion, the fitted command latency
(s) and per-joint servo bandwidth (Hz) (`hardware.episode.identify.fit`), and the error of the
replay with the fitted model. ``--robot-params`` writes the fitted parameters
(`hardware.episode.identify.write_params`).
"""

from __future__ import annotations

import argparse
from typing import Any


def add_args(p: argparse.ArgumentParser) -> None:
    """Replay a ur_rtde recording through the twin's servo model and fit latency and bandwidth."""
    from twin import args as types

    p.add_argument("log", type=types.non_empty,
                   help="ur_rtde CSV recording (timestamp, target_q, actual_q) or a `clutternav run` .rrd")
    p.add_argument("--robot-params", type=types.non_empty, default=None,
                   help="write the fitted servo parameters here (.json)")
    p.add_argument("--json", action="store_true")


def run(args: argparse.Namespace) -> dict[str, Any]:
    from pathlib import Path

    from hardware.episode.identify import fit, read_rrd_joints, read_rtde_csv, simulate, tracking_rms, write_params
    from twin.io import check_writable

    if args.robot_params is not None:
        check_writable(args.robot_params, ".json", what="--robot-params")
    contents = None
    if Path(args.log).suffix == ".rrd":  # read once: the controller stream and the 3F's polls
        from twin.viz.readback import read_recording

        contents = read_recording(args.log)
        log = read_rrd_joints(contents, args.log)
    else:
        log = read_rtde_csv(args.log)
    before = tracking_rms(log, simulate(log, None))
    params = fit(log)
    after = tracking_rms(log, simulate(log, params))
    out: dict[str, Any] = {
        "log": str(args.log), "samples": len(log.t), "duration_s": round(float(log.t[-1]), 4),
        "before": before, "fitted": {"latency_s": params.latency_s, "bandwidth_hz": list(params.bandwidth_hz or ())},
        "after": after, "model": "first-order position servo per joint + command latency",
    }
    fingers = None
    if contents is not None:  # a run's recording also holds the 3F's status polls
        from hardware.episode.gripper_speed import fit_speed, read_rrd_gripper
        from twin.errors import DataError

        polls = read_rrd_gripper(contents)
        try:
            fingers = fit_speed(polls) if polls else None
            out["gripper"] = fingers.to_json() if fingers else None
        except DataError as exc:
            out["gripper"] = {"error": str(exc)}
    if args.robot_params is not None:
        summary = {"before_rms_rad": before["rms_rad"], "after_rms_rad": after["rms_rad"]}
        write_params(args.robot_params, params, summary, fingers)
        out["robot_params"] = str(args.robot_params)
    if not args.json:
        f = out["fitted"]
        print(f"{out['samples']} samples, {out['duration_s']} s")
        bw = " ".join(f"{v:.2f}" for v in f["bandwidth_hz"])
        print(f"latency {f['latency_s'] * 1000:.1f} ms; bandwidth (Hz) {bw}")
        print(f"joint RMS before {before['rms_rad'] * 1000:.3f} mrad, after {after['rms_rad'] * 1000:.3f} mrad")
        if fingers is not None:
            print(f"gripper finger rate {fingers.rate_0:.1f} counts/s at speed 0, {fingers.rate_255:.1f} at 255")
    return out

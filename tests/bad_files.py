"""Doctored copies of the project's own files for the bad-input table (`tests/test_cli_bad_input.py`):
evaluation folders (``config.json`` + ``trials.jsonl``), critic validation tables, critic
weights whose metadata or parameters are broken, episodes, robot params, calibration files,
ur_rtde CSVs, YCB meshes and a truncated recording. `make_all(root)` writes them and returns
``placeholder -> path``."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from policies.evaluation import EvalConfig
from policies.trial_log import config_dict

# A trial that ran, as `policies.evaluation.run_task` records it.
RECORD: dict[str, Any] = {
    "scenario": "stack", "scenario_seed": 1000, "policy": "random", "mode": "delete", "source": "truth",
    "target": "box_00", "success": True, "removals": 3, "attempts": 3, "failures": {}, "disturbance_m": 0.02,
    "moved": 0, "sim_time_s": 1.0, "wall_time_s": 0.5, "error": "", "end": "target", "stuck_reason": "",
    "moved_far": 0, "pushes": 0, "predictions": 0, "prediction_matches": 0, "trial": 0}
# The configuration `_E` of the table runs (so a folder with it resumes rather than being refused).
CONFIG = {"format": "clutternav-eval/1", **config_dict(EvalConfig(("stack",), ("random",), 1))}


def _lines(*recs: Any) -> bytes:
    return "".join((r if isinstance(r, str) else json.dumps(r)) + "\n" for r in recs).encode()


def _latin(d: dict[str, Any]) -> bytes:
    """``d`` as JSON encoded in Latin-1 (not UTF-8: the readers must refuse it)."""
    return json.dumps(d, ensure_ascii=False).encode("latin-1")


def _without(d: dict[str, Any], key: str) -> dict[str, Any]:
    return {k: v for k, v in d.items() if k != key}


# name -> (config.json bytes, trials.jsonl bytes)
EVAL_FOLDERS: dict[str, tuple[bytes, bytes]] = {
    "ev_notjson": (b"{oops", _lines(RECORD)),
    "ev_list": (b"[1, 2]", _lines(RECORD)),
    "ev_colour": (json.dumps({**CONFIG, "colour": "red"}).encode(), _lines(RECORD)),
    "ev_notrials": (json.dumps(_without(CONFIG, "trials")).encode(), _lines(RECORD)),
    "ev_teleport": (json.dumps({**CONFIG, "mode": "teleport"}).encode(), _lines(RECORD)),
    "ev_version": (json.dumps({**CONFIG, "format": "clutternav-eval/9"}).encode(), _lines(RECORD)),
    "ev_trials_text": (json.dumps({**CONFIG, "trials": "10"}).encode(), _lines(RECORD)),
    "ev_latin": (_latin({**CONFIG, "ycb_dir": "/d\u00e9p\u00f4t"}), _lines(RECORD)),
    "ev_noscen": (json.dumps(CONFIG).encode(), _lines(_without(RECORD, "scenario"))),
    "ev_listline": (json.dumps(CONFIG).encode(), _lines(RECORD, "[1, 2]")),
    "ev_trialx": (json.dumps(CONFIG).encode(), _lines({**RECORD, "trial": "x"})),
    "ev_latinrec": (json.dumps(CONFIG).encode(), _latin({**RECORD, "target": "b\u00f6x"}) + b"\n"),
    "ev_negrem": (json.dumps(CONFIG).encode(), _lines({**RECORD, "removals": -3})),
    "ev_nandist": (json.dumps(CONFIG).encode(), _lines({**RECORD, "disturbance_m": float("nan")})),
    "ev_nosuccess": (json.dumps(CONFIG).encode(), _lines(_without(RECORD, "success"))),
    "ev_midgarbage": (json.dumps(CONFIG).encode(), _lines(RECORD, "{oops", {**RECORD, "trial": 1})),
}

# name -> a critic validation file's JSON text (critic-eval --table)
TABLES: dict[str, str] = {
    "tab_garbage": "garbage",
    "tab_empty": "{}",
    "tab_list": "[1]",
    "tab_nores": json.dumps({"weights": "c.pt", "judged_mode": "delete"}),
    "tab_rho": json.dumps({"weights": "c.pt", "judged_mode": "delete", "results": [
        {"scenario": "stack", "spearman_mean": "high", "spearman_ties_mean": 0.1, "best_in_top3": 0.5}]}),
}


# A ClutterNav step as `clutternav demo --json` records it, and doctored copies (clutternav figures).
STEP: dict[str, Any] = {"slot": 1, "object": "box_01", "target_slot": 0, "decision": {
    "q": [0.2, 0.5], "influence": [0.1, 0.0], "score": [0.3, 0.6], "choice": 1, "names": ["box_00", "box_01"]}}


def _decision(**change: Any) -> dict[str, Any]:
    return {**STEP, "decision": {**STEP["decision"], **change}}


EPISODES: dict[str, Any] = {
    "ep_good": STEP,
    "ep_decision_text": {**STEP, "decision": "q"},
    "ep_decision_list": {**STEP, "decision": [0.2, 0.5]},
    "ep_q_text": _decision(q=["0.2", "0.5"]),
    "ep_choice_text": _decision(choice="box_01"),
    "ep_choice_float": _decision(choice=9.7),
    "ep_names_int": _decision(names=[0, 1]),
    "ep_q_nan": _decision(q=[math.nan, math.nan]),
    "ep_q_inf": _decision(q=[math.inf, -math.inf]),
    "ep_step_list": [STEP],
    "ep_noscores": {**STEP, "decision": None},  # the fuzz suite's find: one line, but without the file's name
}


# --robot-params files (hardware.episode.identify.PARAMS_SCHEMA), as `clutternav replay` writes them, doctored.
PARAMS: dict[str, Any] = {"latency_s": 0.01, "bandwidth_hz": [20.0] * 6, "model": "first-order servo + latency"}
ROBOT_PARAMS: dict[str, Any] = {
    "rp_list": [PARAMS],
    "rp_latency_text": {**PARAMS, "latency_s": "0.01"},
    "rp_latency_nan": {**PARAMS, "latency_s": math.nan},
    "rp_five": {**PARAMS, "bandwidth_hz": [20.0] * 5},
    "rp_huge": {**PARAMS, "bandwidth_hz": [1e9] * 6},
    "rp_colour": {**PARAMS, "colour": "red"},
}


def _rtde_csv(rows: int = 50, change: Callable[[list[list[str]]], None] | None = None) -> str:
    """A ur_rtde file recording (timestamp, target_q_0..5, actual_q_0..5) at 500 Hz, changed by ``change``."""
    head = ["timestamp"] + [f"{k}_{j}" for k in ("target_q", "actual_q") for j in range(6)]
    body = [[f"{0.002 * i:.3f}"] + [f"{0.01 * i:.4f}"] * 12 for i in range(rows)]
    if change is not None:
        change(body)
    return "\n".join(",".join(r) for r in [head, *body]) + "\n"


def _set(row: int, col: int, value: str) -> Callable[[list[list[str]]], None]:
    def change(body: list[list[str]]) -> None:
        body[row][col] = value
    return change


# replay logs (hardware.episode.identify.read_rtde_csv): name -> file bytes
RTDE_LOGS: dict[str, bytes] = {
    "csv_latin": _rtde_csv().replace("timestamp", "timestamp_\u00e9t\u00e9", 1).encode("latin-1"),
    "csv_binary": bytes(range(256)) * 8,
    "csv_bigfield": _rtde_csv(change=_set(3, 1, "1" * 200_000)).encode(),
    "csv_nan": _rtde_csv(change=_set(5, 4, "nan")).encode(),
    "csv_back": _rtde_csv(change=_set(20, 0, "0.001")).encode(),
    "csv_gap": _rtde_csv(change=lambda b: [r.__setitem__(0, f"{float(r[0]) + 100:.3f}") for r in b[30:]]).encode(),
}


RTDE_LOGS["csv_header"] = _rtde_csv(rows=0).encode()  # the fuzz suite's find: an IndexError before

# --calibration files (hardware.drivers.calibration.CALIBRATION_SCHEMA) for `run --camera realsense`.
CAL: dict[str, Any] = {"format": "clutternav-camera-calibration/1",
                       "T_base_cam": [[1.0, 0, 0, 0.5], [0, -1.0, 0, 0], [0, 0, -1.0, 1.0], [0, 0, 0, 1.0]]}
CALIBRATIONS: dict[str, Any] = {
    "cal_colour": {**CAL, "colour": "red"},
    "cal_version": {**CAL, "format": "clutternav-camera-calibration/9"},
    "cal_nan": {**CAL, "T_base_cam": [[math.nan, 0, 0, 0.5], *CAL["T_base_cam"][1:]]},
    "cal_text": {**CAL, "T_base_cam": "identity"},
    "cal_missing": {"format": CAL["format"]},
}


def _box_obj(size: tuple[float, float, float], faces: str = "") -> str:
    """A closed box mesh (OBJ) of ``size`` (m), and extra face lines."""
    sx, sy, sz = size
    v = [f"v {x} {y} {z}" for x in (0, sx) for y in (0, sy) for z in (0, sz)]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    return "\n".join([*v, *(f"f {' '.join(str(i + 1) for i in q)}" for q in quads)]) + "\n" + faces


# official-layout YCB folders (NNN_name/google_16k/textured.obj) with a mesh CoACD must never see
MESHES: dict[str, str] = {
    "mesh_km": _box_obj((1000.0, 1000.0, 1000.0)),  # 1 km wide: once a 931 GiB allocation
    "mesh_face_text": _box_obj((0.1, 0.1, 0.1), "f 1 2 x\n"),  # a ValueError before
    "mesh_face_range": _box_obj((0.1, 0.1, 0.1), "f 1 2 99\n"),  # an IndexError before
}


def _truncated_rrd(path: Path) -> None:
    """A Rerun recording of 40 ClutterNav decisions (`twin.viz.log_decision`, as ``clutternav
    demo`` logs them) cut off before its footer and its last third (a writer killed mid-run)."""
    import rerun as rr

    from twin.viz.decision import DecisionStep
    from twin.viz.decision_log import log_decision
    from twin.viz.mujoco_log import SIM_TIME

    full = path.with_name("full.rrd.part")
    rec = rr.RecordingStream("clutternav-bad-files")
    rec.save(str(full))
    for k in range(40):
        rec.set_time(SIM_TIME, duration=0.5 * k)
        log_decision(rec, DecisionStep.from_record(k, {**STEP, "names": ["box_00", "box_01"]}))
    rec.flush()
    rec.disconnect()
    body = full.read_bytes()
    full.unlink()
    path.write_bytes(body[: len(body) * 2 // 3])


def _weights(root: Path) -> dict[str, Path]:
    """Copies of the shipped delete critic with doctored metadata or parameters."""
    import torch

    from policies.weights import shipped_weights

    blob = torch.load(shipped_weights("delete"), weights_only=True)
    meta = blob["metadata"]
    changes: dict[str, Callable[[dict[str, Any]], dict[str, Any]]] = {
        "w_nan": lambda b: {**b, "state_dict": {k: torch.full_like(v, math.nan) for k, v in b["state_dict"].items()}},
        "w_inf": lambda b: {**b, "state_dict": {k: torch.full_like(v, math.inf) for k, v in b["state_dict"].items()}},
        "w_meta_text": lambda b: {**b, "metadata": {**meta, "n_max": "40"}},
        "w_meta_key": lambda b: {**b, "metadata": {**meta, "colour": "red"}},
        "w_meta_list": lambda b: {**b, "metadata": [meta]},
        "w_meta_gamma": lambda b: {**b, "metadata": {**meta, "gamma": float("nan")}},
        "w_version": lambda b: {**b, "format": "clutternav-critic/9"},
    }
    out = {}
    for name, change in changes.items():
        out[name] = root / f"{name}.pt"
        torch.save(change(blob), out[name])
    paper = torch.load(shipped_weights("delete").with_name("critic_delete_paper.pt"), weights_only=True)
    out["w_nan_paper"] = root / "w_nan_paper.pt"  # the features `train` uses by default
    torch.save(changes["w_nan"](paper), out["w_nan_paper"])
    out["w_garbage"] = root / "w_garbage.pt"
    out["w_garbage"].write_bytes(b"garbage, not a torch file\n")
    return out


def make_all(root: Path) -> dict[str, Path]:
    """Write every doctored file under ``root``; returns ``placeholder -> path``."""
    out: dict[str, Path] = {}
    for name, (cfg, trials) in EVAL_FOLDERS.items():
        folder = root / name
        folder.mkdir()
        (folder / "config.json").write_bytes(cfg)
        (folder / "trials.jsonl").write_bytes(trials)
        out[name] = folder
    for name, body in TABLES.items():
        folder = root / name
        folder.mkdir()
        (folder / "a_delete.json").write_text(body)
        out[name] = folder
    for name, step in EPISODES.items():
        out[name] = root / f"{name}.json"
        out[name].write_text(json.dumps({"scenario": "stack", "seed": 1, "steps": [step]}))
    for name, params in ROBOT_PARAMS.items():
        out[name] = root / f"{name}.json"
        out[name].write_text(json.dumps(params))
    for name, body in RTDE_LOGS.items():
        out[name] = root / f"{name}.csv"
        out[name].write_bytes(body)
    for name, cal in CALIBRATIONS.items():
        out[name] = root / f"{name}.json"
        out[name].write_text(json.dumps(cal))
    for k, (name, body) in enumerate(MESHES.items()):
        mesh = root / name / f"09{k}_{name}" / "google_16k" / "textured.obj"
        mesh.parent.mkdir(parents=True)
        mesh.write_text(body)
        out[name] = root / name
    out["rrd_trunc"] = root / "rrd_trunc.rrd"
    _truncated_rrd(out["rrd_trunc"])
    out["fifo_eval"] = root / "fifo_eval"  # an eval folder whose config.json is a FIFO
    out["fifo_eval"].mkdir()
    os.mkfifo(out["fifo_eval"] / "config.json")
    out["fifo"] = root / "fifo.json"
    os.mkfifo(out["fifo"])  # nobody ever writes it: a reader that opens it waits for ever
    weights = root / "weights"
    weights.mkdir()
    return {**out, **_weights(weights)}

"""Bad input of every kind, over every sub-command: exit code 2, one stderr line that names
the argument (or the file) and the accepted range, and nothing written.

`CASES` is the table (``python -m tests.test_cli_bad_input`` prints its size per command).
Placeholders: ``{tmp}`` the test's folder (must stay as it was), ``{file}`` a plain file there,
``{empty}`` an empty folder, ``{lib}`` a YCB folder with one tee-shaped object, ``{nomesh}`` one
whose object folder holds no mesh, ``{flat}`` / ``{thin}`` official-layout meshes that cannot be
decomposed (no volume; 1 mm thin: no cache file may be left beside them), ``{long}`` a path
whose last name is 300 bytes long.
"""

from __future__ import annotations

import json
import shutil
import sys
from collections import Counter
from pathlib import Path

import pytest

L = "a" * 300
_R = ["run", "--robot", "127.0.55.1", "--gripper", "127.0.55.1", "--camera", "twin", "--dry-run"]
_E = ["eval", "--trials", "1", "--scenarios", "stack", "--policies", "random", "--out", "{tmp}/e"]
_T = ["train", "--steps", "200", "--out", "{tmp}/c.pt"]
_TL = ["train", "--out", "{tmp}/c.pt", "--features", "extended", "--from-labels"]
_LB = ["labels", "--scenarios", "covered", "--out", "{tmp}/l"]
_C = ["run", "--robot", "127.0.55.1", "--gripper", "127.0.55.1", "--camera", "realsense", "--policy", "random",
      "--calibration"]
_Y = ["scene", "--scenario", "ycb", "--objects", "1", "--ycb-dir"]
_DS = ["dataset", "inspect"]
_DX = ["dataset", "export"]
_TD = ["train", "--out", "{tmp}/c.pt", "--from-dataset"]

# (argv, text the one stderr line must contain)
CASES: list[tuple[list[str], str]] = [
    # negative / huge seeds (numpy and gymnasium crash on them)
    (["scene", "--scenario", "stack", "--seed", "-1"], "--seed"),
    (["scene", "--scenario", "stack", "--seed", str(2**40)], "0..4294967295"),
    (["scene", "--scenario", "stack", "--seed", "x"], "--seed"),
    (["remove", "--scenario", "stack", "--top", "--seed", "-1"], "--seed"),
    (["perceive", "--scenario", "stack", "--seed", "-1"], "--seed"),
    (["score", "--scenario", "stack", "--seed", "-1"], "--seed"),
    (["demo", "--seed", "-1", "--rrd", "{tmp}/d.rrd"], "--seed"),
    (["emulate", "--seed", "-1"], "--seed"),
    ([*_R, "--seed", "-1"], "--seed"),
    ([*_T, "--seed", "-1"], "--seed"),
    ([*_E, "--seed", "-1"], "--seed"),
    ([*_E, "--seed", "4294967295", "--trials", "2"], "--seed"),
    # unknown and empty names
    (["score", "--scenario", "nope"], "--scenario"),
    (["score", "--scenario", "stack", "--target", ""], "--target"),
    (["scene", "--scenario", "stack", "--target", " "], "--target"),
    (["remove", "--scenario", "stack", "--object", ""], "--object"),
    (["run", "--robot", "", "--gripper", "h", "--camera", "twin"], "--robot"),
    ([*_R, "--scenario", "ycb"], "--scenario"),
    (["demo", "--scenario", "nope", "--rrd", "{tmp}/d.rrd"], "unknown scenario 'nope'"),
    # lists with empty items
    (["critic-eval", "--scenarios", ",,"], "--scenarios"),
    (["critic-eval", "--scenarios", "stack,,wall"], "--scenarios"),
    (["critic-eval", "--scenarios", "stack,stack"], "--scenarios"),
    ([*_T, "--scenarios", ",,"], "--scenarios"),
    ([*_E, "--scenarios", ",,"], "--scenarios"),
    ([*_E, "--policies", ",,"], "--policies"),
    (["critic-eval", "--weights", ""], "--weights"),
    (["critic-eval", "--weights", "a.pt,,b.pt"], "--weights"),
    ([*_E, "--reuse", ""], "--reuse"),
    # seed lists and ranges
    (["critic-eval", "--seeds=-5-3"], "--seeds"),
    (["critic-eval", "--seeds", "0-1000000000"], "--seeds"),
    (["critic-eval", "--seeds", "5-3"], "--seeds"),
    (["critic-eval", "--seeds", "1,,2"], "--seeds"),
    # counts and ranges
    ([*_E, "--max-steps", "0"], "--max-steps"),
    ([*_E, "--max-steps", "-1"], "--max-steps"),
    ([*_E, "--trials", "0"], "--trials"),
    ([*_E, "--workers", "0"], "--workers"),
    (["demo", "--max-steps", "0", "--rrd", "{tmp}/d.rrd"], "--max-steps"),
    ([*_R, "--max-steps", "0"], "--max-steps"),
    ([*_T, "--steps", "0"], "--steps"),
    ([*_T, "--max-episode-steps", "0"], "--max-episode-steps"),
    ([*_T, "--learning-starts", "-1"], "--learning-starts"),
    ([*_T, "--checkpoint-every", "0"], "--checkpoint-every"),
    ([*_T, "--envs", "0"], "--envs"),
    (["perceive", "--scenario", "stack", "--stride", "0"], "--stride"),
    (["perceive", "--scenario", "stack", "--stride", "100000"], "--stride"),
    (["bench", "scene", "--seeds", "0"], "--seeds"),
    (["bench", "scene", "--seeds", "-1"], "--seeds"),
    (["bench", "scene", "--steps", "0"], "--steps"),
    (["bench", "removal", "--predict", "-1"], "--predict"),
    # floats: NaN, infinity, out of range
    (["scene", "--scenario", "ycb", "--ycb-dir", "{lib}", "--density", "nan"], "--density"),
    (["emulate", "--realtime-factor", "0"], "--realtime-factor"),
    (["emulate", "--duration", "-1"], "--duration"),
    (["emulate", "--offset-cell", "harsh", "--duration", "1"], "--offset-cell harsh needs --physics-offsets"),
    (["emulate", "--duration", "nan"], "--duration"),
    ([*_R, "--timeout", "0"], "--timeout"),
    ([*_R, "--timeout", "inf"], "--timeout"),
    # ports
    (["emulate", "--rtde-port", "70000"], "--rtde-port"),
    (["emulate", "--modbus-port", "-1"], "--modbus-port"),
    ([*_R, "--gripper-port", "70000"], "--gripper-port"),
    ([*_R, "--state-port", "0"], "--state-port"),
    # malformed eval configurations (recorded as crashed trials with exit 0 before)
    ([*_E, "--scenarios", "stack:foo"], "stack takes no target kind"),
    ([*_E, "--scenarios", "heap"], "unknown scenario 'heap'"),
    ([*_E, "--scenarios", "ycb:spoon", "--ycb-dir", "{lib}"], "tee_shape"),
    ([*_E, "--scenarios", "ycb:hammer", "--ycb-dir", "{empty}"], "no YCB meshes"),
    ([*_E, "--scenarios", "ycb:hammer", "--ycb-dir", "{file}"], "is a file, expected a folder"),
    # YCB folders and meshes
    (["scene", "--scenario", "ycb", "--ycb-dir", "{file}"], "is a file, expected a folder"),
    (["score", "--scenario", "ycb", "--ycb-dir", "{empty}"], "no YCB meshes"),
    (["perceive", "--scenario", "ycb", "--ycb-dir", "{empty}"], "no YCB meshes"),
    (["scene", "--scenario", "ycb", "--ycb-dir", "{nan}", "--objects-list", "bad", "--objects", "1"],
     "collision_vhacd.obj: 1 vertices are not finite"),
    (["scene", "--scenario", "ycb", "--ycb-dir", "{nomesh}"], "no YCB meshes"),
    (["scene", "--scenario", "ycb", "--ycb-dir", "{lib}", "--objects-list", "spoon"], "unknown YCB object 'spoon'"),
    (["scene", "--scenario", "ycb", "--ycb-dir", "{lib}", "--objects-list", "tee_shape,tee_shape"],
     "--objects-list names tee_shape twice"),
    (["scene", "--scenario", "ycb", "--ycb-dir", "{urdf_text}", "--objects-list", "tee_shape", "--objects", "1"],
     "model.urdf: <mass value> must be a number of kg, got 'heavy'"),
    (["scene", "--scenario", "ycb", "--ycb-dir", "{urdf_inf}", "--objects-list", "tee_shape", "--objects", "1"],
     "mass must be in (0, 50] kg, got 'inf'"),
    (["scene", "--scenario", "ycb", "--ycb-dir", "{urdf_huge}", "--objects-list", "tee_shape", "--objects", "1"],
     "mass must be in (0, 50] kg, got '1e9'"),
    ([*_E, "--scenarios", "mixed:spoon", "--ycb-dir", "{lib}"], "tee_shape"),
    # meshes that cannot be decomposed: refused before CoACD runs, no cache file left beside them
    (["scene", "--scenario", "ycb", "--ycb-dir", "{flat}", "--objects-list", "flat", "--objects", "1"],
     "textured.obj: the mesh has no volume"),
    (["remove", "--scenario", "ycb", "--ycb-dir", "{thin}", "--objects-list", "sheet", "--objects", "1", "--top"],
     "mm thin"),
    # output paths that cannot be written: checked before the work
    (["scene", "--scenario", "stack", "--rrd", "{file}/x.rrd"], "is a file, not a folder"),
    (["scene", "--scenario", "stack", "--rrd", "{tmp}/" + L + ".rrd"], "bytes long"),
    (["scene", "--scenario", "stack", "--rrd", "{tmp}/x.txt"], ".rrd"),
    (["scene", "--scenario", "stack", "--rrd", ""], "empty"),
    (["remove", "--scenario", "stack", "--top", "--rrd", "{tmp}/nodir/r.rrd"], "does not exist"),
    (["perceive", "--scenario", "stack", "--rrd", "{tmp}/" + L + ".rrd"], "bytes long"),
    (["demo", "--rrd", "{file}/d.rrd"], "afile is a file"),
    (["demo", "--rrd", "{tmp}/" + L + ".rrd"], "bytes long"),
    (["demo", "--rrd", "{tmp}/sub/d.txt"], ".rrd"),
    ([*_R, "--scenario", "stack", "--rrd", "{file}/r.rrd"], "is a file, not a folder"),
    (["train", "--steps", "10", "--out", "{tmp}/" + L + ".pt"], "bytes long"),
    (["train", "--steps", "10", "--out", "{file}/c.pt"], "is a file, not a folder"),
    ([*_T, "--plot", "{tmp}/nodir/p.png"], "--plot"),
    ([*_T, "--plot", "{tmp}/" + L + ".png"], "--plot"),
    ([*_T, "--plot", "{tmp}/p.jpg"], "--plot"),
    ([*_T, "--log-dir", "{file}/logs"], "--log-dir"),
    ([*_T, "--init-critic", "{empty}"], "is a folder, expected a file"),
    ([*_E, "--out", "{tmp}/" + L], "bytes long"),
    ([*_E, "--out", "{file}/e"], "is a file, not a folder"),
    ([*_E, "--out", "{file}"], "is a file, expected a folder"),
    ([*_E, "--weights", "{empty}"], "is a folder, expected a file"),
    (["eval", "--report", "{file}"], "is a file, expected a folder"),
    (["critic-eval", "--table", "{file}"], "is a file, expected a folder"),
    (["critic-eval", "--out", "{file}"], "is a file, expected a folder"),
    (["score", "--scenario", "stack", "--weights", "{empty}"], "is a folder, expected a .pt file"),
    # dense labels and the critics trained on them
    ([*_TL, "{tmp}/nowhere"], "does not exist"),
    ([*_TL, "{empty}"], "manifest.json does not exist"),
    ([*_TL, "{labels_doctored}"], "SHA-256"),
    ([*_TL, "{labels_v0}"], "label version"),
    ([*_TL, "{labels_feat}"], "another feature set"),
    ([*_TL, "{labels_none}"], "no shards"),
    ([*_TL, "{labels}", "--arch", "gnn"], "--arch"),
    ([*_TL, "{labels}", "--steps", "10"], "--steps"),
    ([*_TL, "{labels}", "--d-model", "10", "--heads", "3"], "divisible"),
    ([*_TL, "{labels}", "--epochs", "0"], "--epochs"),
    ([*_TL, ",,"], "--from-labels"),
    ([*_LB, "--depth", "0"], "--depth"),
    ([*_LB, "--scenes", "0"], "--scenes"),
    ([*_LB, "--behaviours", "oracle"], "unknown behaviour policy 'oracle'"),
    (["labels", "--out", "{file}"], "is a file"),
    (["labels", "--inspect", "{empty}"], "manifest.json does not exist"),
    ([*_E, "--lookahead-budget", "0"], "--lookahead-budget"),
    ([*_E, "--policies", "lookahead"], "needs --mode physical"),
    ([*_E, "--policies", "clutternav_exposure", "--weights", "{labels}/manifest.json"], "critic weights"),
    # the evaluation folder's files (policies.eval_files): --report, resume and --reuse read them
    (["eval", "--report", "{ev_notjson}"], "config.json: not JSON"),
    (["eval", "--report", "{ev_list}"], "config.json: expected a JSON object (eval config), got a list"),
    (["eval", "--report", "{ev_colour}"], "config.json: unknown field 'colour'"),
    (["eval", "--report", "{ev_notrials}"], "config.json: field 'trials' of the eval config is missing"),
    (["eval", "--report", "{ev_teleport}"], "config.json: field 'mode' is 'teleport'; allowed: delete, physical"),
    (["eval", "--report", "{ev_version}"], "field 'format' is 'clutternav-eval/9'; allowed: clutternav-eval/1"),
    (["eval", "--report", "{ev_trials_text}"], "field 'trials' must be an integer"),
    (["eval", "--report", "{ev_latin}"], "config.json: not UTF-8 text (byte 0xe9"),
    (["eval", "--report", "{ev_noscen}"], "trials.jsonl line 1: field 'scenario' of the trial record is missing"),
    (["eval", "--report", "{ev_listline}"], "trials.jsonl line 2: expected a JSON object (trial record), got a list"),
    (["eval", "--report", "{ev_trialx}"], "field 'trial' must be an integer, got a string 'x'"),
    (["eval", "--report", "{ev_latinrec}"], "trials.jsonl line 1: not UTF-8 text"),
    (["eval", "--report", "{ev_negrem}"], "field 'removals' must be in 0..inf, got -3"),
    (["eval", "--report", "{ev_nandist}"], "field 'disturbance_m' must be a finite number, got nan"),
    (["eval", "--report", "{ev_nosuccess}"], "field 'success' of the trial record is missing"),
    (["eval", "--report", "{ev_midgarbage}"], "trials.jsonl line 2: not JSON"),
    ([*_E, "--out", "{ev_nandist}"], "field 'disturbance_m' must be a finite number"),  # a resumed run
    ([*_E, "--out", "{ev_colour}"], "unknown field 'colour'"),
    ([*_E, "--reuse", "{ev_colour}"], "unknown field 'colour'"),
    ([*_E, "--reuse", "{ev_negrem}"], "field 'removals' must be in 0..inf"),
    # critic validation tables (policies.validation_file)
    (["critic-eval", "--table", "{tab_garbage}"], "a_delete.json: not JSON"),
    (["critic-eval", "--table", "{tab_empty}"], "field 'judged_mode' of the critic validation is missing"),
    (["critic-eval", "--table", "{tab_list}"], "expected a JSON object (critic validation), got a list"),
    (["critic-eval", "--table", "{tab_nores}"], "field 'results' of the critic validation is missing"),
    (["critic-eval", "--table", "{tab_rho}"], "field 'results' item 0: field 'spearman_mean' must be a number"),
    # critic weights: metadata checked (policies.weights.META_SCHEMA), parameters finite
    (["score", "--scenario", "stack", "--weights", "{w_meta_text}"], "field 'n_max' must be an integer"),
    (["score", "--scenario", "stack", "--weights", "{w_meta_key}"], "unknown field 'colour'"),
    (["score", "--scenario", "stack", "--weights", "{w_meta_list}"], "expected a JSON object (critic metadata)"),
    (["score", "--scenario", "stack", "--weights", "{w_meta_gamma}"], "field 'gamma' must be a finite number"),
    (["score", "--scenario", "stack", "--weights", "{w_version}"], "not a clutternav-critic/1 file"),
    # episode JSON for the figures (twin.viz.decision.STEP_SCHEMA)
    (["figures", "{ep_decision_text}", "--out", "{tmp}/f"], "step 0: field 'decision' expected a JSON object"),
    (["figures", "{ep_decision_list}", "--out", "{tmp}/f"], "got a list"),
    (["figures", "{ep_q_text}", "--out", "{tmp}/f"], "field 'q' item 0: must be a number, got a string '0.2'"),
    (["figures", "{ep_choice_text}", "--out", "{tmp}/f"], "field 'choice' must be an integer"),
    (["figures", "{ep_choice_float}", "--out", "{tmp}/f"], "field 'choice' must be an integer, got a number 9.7"),
    (["figures", "{ep_names_int}", "--out", "{tmp}/f"], "field 'names' item 0: must be a string"),
    (["figures", "{ep_q_nan}", "--out", "{tmp}/f"], "must be a finite number, got nan"),
    (["figures", "{ep_q_inf}", "--out", "{tmp}/f"], "must be a finite number, got inf"),
    (["figures", "{ep_step_list}", "--out", "{tmp}/f"], "step 0: expected a JSON object (step record), got a list"),
    (["figures", "{ep_good}", "--out", ""], "output folder is empty"),
    # --robot-params (hardware.episode.identify.PARAMS_SCHEMA), read before anything connects
    ([*_R, "--robot-params", "{fifo}"], "not a regular file"),
    ([*_R, "--robot-params", "{rp_list}"], "expected a JSON object (robot params), got a list"),
    ([*_R, "--robot-params", "{rp_latency_text}"], "field 'latency_s' must be a number"),
    ([*_R, "--robot-params", "{rp_latency_nan}"], "field 'latency_s' must be a finite number"),
    ([*_R, "--robot-params", "{rp_five}"], "must hold 6 values (one per joint) or none, got 5"),
    ([*_R, "--robot-params", "{rp_huge}"], "field 'bandwidth_hz' item 0: must be in [0.1, 200.0]"),
    ([*_R, "--robot-params", "{rp_colour}"], "unknown field 'colour'"),
    (["eval", "--report", "{fifo_eval}"], "config.json: not a regular file"),
    # ur_rtde recordings for replay (hardware.episode.identify.read_rtde_csv)
    (["replay", "{csv_latin}"], "not UTF-8 text (byte 0xe9"),
    (["replay", "{csv_binary}"], "csv_binary.csv: not UTF-8 text"),
    (["replay", "{csv_bigfield}"], "not a CSV recording (field larger than field limit"),
    (["replay", "{csv_nan}"], "row 7 column target_q_3 is nan (every value must be finite)"),
    (["replay", "{csv_back}"], "timestamp goes back at row 22"),
    (["replay", "{csv_gap}"], "timestamps jump by 100.002 s at row 32"),
    (["replay", "{fifo}"], "not a regular file"),
    # values that parse but make no physical sense, and options that contradict each other
    (["remove", "--scenario", "stack", "--top", "--moved-threshold", "inf"], "--moved-threshold"),
    (["remove", "--scenario", "stack", "--top", "--moved-threshold", "1e-300"], ">= 0.001 and <= 0.5 m"),
    (["remove", "--scenario", "stack", "--top", "--contact-force", "1e9"], "contact force must be in (0, 60] N"),
    ([*_E, "--mode", "physical", "--contact-force", "1e9"], "--contact-force"),
    ([*_E, "--mode", "physical", "--contact-force", "nan"], "--contact-force"),
    ([*_R, "--contact-force", "1e9"], "--contact-force"),
    ([*_R, "--max-tcp-speed", "inf"], "--max-tcp-speed"),
    ([*_R, "--max-tcp-speed", "1e9"], "<= 1 m/s"),
    ([*_R, "--max-tcp-speed", "0"], "--max-tcp-speed"),
    (["emulate", "--servo-bandwidth", "1,,2,3,4,5,6"], "has an empty item"),
    (["emulate", "--servo-bandwidth", "1,2,3,4,5,6,"], "has an empty item"),
    ([*_E, "--predict", "2"], "--mode delete removes without grasping"),  # eval's default mode is delete
    (["remove", "--scenario", "stack", "--top", "--mode", "delete", "--predict", "1"], "--predict"),
    ([*_R, "--rtde-log", "{tmp}/r.csv"], "--dry-run sends nothing"),
    (["train", "--steps", "10", "--out", "{tmp}/c.pt"], "--learning-starts 100 must be below --steps 10"),
    (["train", "--steps", "50", "--learning-starts", "50", "--out", "{tmp}/c.pt"], "--learning-starts 50"),
    (["train", "--algo", "her", "--steps", "30", "--learning-starts", "0", "--out", "{tmp}/c.pt"],
     "--max-episode-steps + 1"),
    (["score", "--scenario", "stack", "--weights", "{w_nan}"], "holds NaN or infinite values (unusable)"),
    (["score", "--scenario", "stack", "--weights", "{w_inf}"], "holds NaN or infinite values (unusable)"),
    (["critic-eval", "--weights", "{w_nan}"], "holds NaN or infinite values (unusable)"),
    (["critic-eval", "--weights", "{w_garbage}"], "unreadable or truncated"),
    ([*_E, "--weights", "{w_garbage}"], "w_garbage.pt: unreadable or truncated"),  # random reads no critic
    ([*_E, "--weights", "{w_nan}"], "holds NaN or infinite values (unusable)"),
    ([*_E, "--policies", "clutternav", "--weights", "{w_inf}"], "holds NaN or infinite values (unusable)"),
    ([*_T, "--init-critic", "{w_nan_paper}"], "holds NaN or infinite values (unusable)"),
    ([*_T, "--init-critic", "{w_garbage}"], "unreadable or truncated"),
    ([*_T, "--resume", "{file}"], "not an SB3 checkpoint"),
    ([*_T, "--resume", "{w_nan}"], "not an SB3 checkpoint (data missing in the zip)"),  # a torch file is a zip too
    ([*_LB, "--weights", "{w_nan}"], "holds NaN or infinite values (unusable)"),
    (["demo", "--rrd", "{tmp}/d.rrd", "--weights", "{w_nan}"], "holds NaN or infinite values (unusable)"),
    # found by the fuzz suite (tests/test_fuzz.py) or added with it: each failed before its fix
    (["replay", "{csv_header}"], "csv_header.csv: needs at least 10 samples, got 0"),
    (["figures", "{rrd_trunc}", "--out", "{tmp}/f"], "rrd_trunc.rrd: a truncated Rerun recording"),
    (["figures", "{ep_noscores}", "--out", "{tmp}/f"], "ep_noscores.json: step 0 has no planner scores"),
    ([*_C, "{cal_colour}"], "cal_colour.json: unknown field 'colour'"),
    ([*_C, "{cal_version}"], "field 'format' is 'clutternav-camera-calibration/9'"),
    ([*_C, "{cal_nan}"], "field 'T_base_cam' item 0: item 0: must be a finite number, got nan"),
    ([*_C, "{cal_text}"], "field 'T_base_cam' must be a list, got a string"),
    ([*_C, "{cal_missing}"], "field 'T_base_cam' of the camera calibration is missing"),
    ([*_TL, "{labels_nmax}"], "manifest.json: field 'n_max' must be an integer, got a string '40'"),
    ([*_TL, "{labels_colour}"], "manifest.json: unknown field 'colour'"),
    ([*_Y, "{mesh_km}", "--objects-list", "mesh_km"], "textured.obj: the mesh is 1000 m wide; at most 1 m"),
    ([*_Y, "{mesh_face_text}", "--objects-list", "mesh_face_text"], "line 15 is not a face of vertex indices"),
    ([*_Y, "{mesh_face_range}", "--objects-list", "mesh_face_range"], "face names vertex 99; the file has 8"),
    # LeRobot v3 datasets (twin.dataset.reader): checked before anything is decoded or written
    ([*_DS, "{tmp}/nope"], "dataset {tmp}/nope does not exist"),
    ([*_DS, "{empty}"], "is not a LeRobot dataset: meta/info.json is missing"),
    ([*_DS, "{ds_v21}"], "field 'codebase_version' is 'v2.1'; allowed: v3.0"),
    ([*_DS, "{ds_novideo}"], "the video videos/observation.images.overhead/chunk-000/file-000.mp4 is missing"),
    ([*_DS, "{ds_feat}"], "the columns of feature set 'extended' differ from this code's"),
    ([*_DS, "{ds_nodata}"], "data/chunk-000/file-000.parquet is missing"),
    ([*_DS, "{dataset}", "{dataset}"], "takes one dataset folder, got 2"),
    ([*_DX, "{ds_eval}", "--out", "{tmp}/x"], "is an evaluation folder: it holds no episode recordings"),
    ([*_DX, "{file}", "--out", "{tmp}/x"], "is a file; a run's episodes are a dataset folder"),
    ([*_DX, "{dataset}"], "dataset export needs --out DIR"),
    ([*_DX, "{dataset}", "--out", "{dataset}"], "exists; give a new folder"),
    ([*_DX, "{dataset}", "--out", "{tmp}/x", "--episodes", "99"], "--episodes 99: the runs hold episodes 0.."),
    ([*_DX, "{dataset}", "{ds_v21}", "--out", "{tmp}/x"], "'v2.1'; allowed: v3.0"),
    (["dataset", "replay", "{dataset}", "--episode", "99"], "--episode 99: the dataset has episodes 0.."),
    ([*_DS, "{dataset}", "--episode", "99"], "--episode 99: the dataset has episodes 0.."),
    ([*_DX, "{dataset}", "--out", "{tmp}/x", "--episode", "0"], "--episode belongs to dataset inspect and replay"),
    ([*_TD, "{ds_v21}"], "'v2.1'; allowed: v3.0"),
    ([*_TD, "{ds_eval}"], "is an evaluation folder"),
    ([*_TD, "{dataset}", "--init-critic", "{w_garbage}"], "unreadable or truncated"),
    ([*_TD, "{dataset}", "--features", "paper"], "keeps the start critic's feature set (extended)"),
    ([*_TD, "{dataset}", "--arch", "mlp"], "keeps the start critic's architecture"),
    (["demo", "--rrd", "{tmp}/d.rrd", "--dataset", "{dataset}"], "exists; give a new folder"),
    # run --dataset: checked before anything connects (the robot address below answers nothing)
    ([*_R, "--dataset", "{tmp}/ds"], "--dataset records what the robot measured; --dry-run sends nothing"),
    ([*_R[:-1], "--dataset", "{dataset}"], "--dataset {dataset} exists; give a new folder"),
    ([*_R[:-1], "--dataset", "{empty}"], "exists; give a new folder"),
    ([*_R[:-1], "--dataset", "{file}/ds"], "is a file, not a folder"),
    ([*_E, "--dataset", "{tmp}/ds"], "--dataset records the robot's frames: it needs --mode physical"),
    ([*_E, "--mode", "physical", "--dataset", "{dataset}"], "exists; give a new folder"),
    ([*_E, "--mode", "physical", "--dataset", "{tmp}/ds", "--backend", "ray", "--address", "127.0.0.1:1"],
     "--dataset with --address"),
    (["eval", "--report", "{tmp}", "--dataset", "{tmp}/ds"], "--report only regenerates a report"),
]


def _hull(lo: tuple[float, ...], hi: tuple[float, ...]) -> list[str]:
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    return [f"v {x} {y} {z}" for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)]


def _faces(base: int) -> list[str]:
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    return [f"f {' '.join(str(base + i + 1) for i in q)}" for q in quads]


def make_fixtures(root: Path) -> dict[str, Path]:
    """Every placeholder's file or folder, written under ``root`` (also `scripts/hostile_run.py`'s)."""
    (root / "afile").write_text("x")
    (root / "empty").mkdir()
    tee = root / "lib" / "YcbTeeShape"
    tee.mkdir(parents=True)
    (tee / "collision_vhacd.obj").write_text("\n".join(
        ["o handle", *_hull((-0.01, -0.06, 0), (0.01, 0.06, 0.02)), *_faces(0),
         "o head", *_hull((-0.04, 0.06, 0), (0.04, 0.08, 0.02)), *_faces(8)]) + "\n")
    bad = root / "nan" / "YcbBad"
    bad.mkdir(parents=True)
    (bad / "collision_vhacd.obj").write_text("v nan 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 2 3 4\nf 1 3 4\n")
    (root / "nomesh" / "YcbThing").mkdir(parents=True)  # a YCB-like folder without any mesh
    (root / "nomesh" / "YcbThing" / "model.urdf").write_text("<robot/>")
    flat = root / "flat" / "099_flat" / "google_16k"  # official layout, a mesh with no volume
    flat.mkdir(parents=True)
    (flat / "textured.obj").write_text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0.1 0.1 0\nf 1 2 3\nf 2 4 3\n")
    thin = root / "thin" / "098_sheet" / "google_16k"  # a closed box 1 mm thin
    thin.mkdir(parents=True)
    (thin / "textured.obj").write_text("\n".join([*_hull((0, 0, 0), (0.1, 0.1, 0.001)), *_faces(0)]) + "\n")
    for name, mass in (("urdf_text", "heavy"), ("urdf_inf", "inf"), ("urdf_huge", "1e9")):
        shutil.copytree(root / "lib", root / name)  # the tee with a model.urdf whose mass is wrong
        (root / name / "YcbTeeShape" / "model.urdf").write_text(
            f'<robot name="t"><link name="l"><inertial><mass value="{mass}"/></inertial></link></robot>')
    labels = Path(__file__).parent / "data" / "labels_small"
    out = {"file": root / "afile", "empty": root / "empty", "lib": root / "lib", "nan": root / "nan", "labels": labels,
           **{n: root / n for n in ("urdf_text", "urdf_inf", "urdf_huge")},
           "nomesh": root / "nomesh", "flat": root / "flat", "thin": root / "thin"}
    for name in ("labels_doctored", "labels_v0", "labels_feat", "labels_none", "labels_nmax", "labels_colour"):
        shutil.copytree(labels, root / name)
        out[name] = root / name
    shard = sorted((root / "labels_doctored" / "shards").glob("*.npz"))[0]
    shard.write_bytes(shard.read_bytes()[:-100])
    for name, change in (("labels_v0", {"label_version": 0}), ("labels_feat", {"feature_sets": {"extended": ["x"]}}),
                         ("labels_nmax", {"n_max": "40"}), ("labels_colour", {"colour": 1})):
        man = json.loads((root / name / "manifest.json").read_text())
        (root / name / "manifest.json").write_text(json.dumps({**man, **change}))
    shutil.rmtree(root / "labels_none" / "shards")
    out.update(_datasets(root))
    from tests.bad_files import make_all

    (root / "doctored").mkdir()
    return {**out, **make_all(root / "doctored")}


@pytest.fixture(scope="module")
def fixtures(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return make_fixtures(tmp_path_factory.mktemp("inputs"))
def _datasets(root: Path) -> dict[str, Path]:
    """The committed offset-cell dataset and doctored copies of it (another format version, no
    video, another feature set, no data file), and an evaluation folder (no episode recordings)."""
    data = Path(__file__).parent / "data" / "dataset_offset"
    out = {"dataset": data}
    for name in ("ds_v21", "ds_novideo", "ds_feat", "ds_nodata"):
        shutil.copytree(data, root / name)
        out[name] = root / name
    info = json.loads((root / "ds_v21" / "meta/info.json").read_text())
    (root / "ds_v21" / "meta/info.json").write_text(json.dumps({**info, "codebase_version": "v2.1"}))
    shutil.rmtree(root / "ds_novideo" / "videos")
    meta = json.loads((root / "ds_feat" / "meta/clutternav.json").read_text())
    meta["feature_sets"]["extended"] = meta["feature_sets"]["extended"][:-1]
    (root / "ds_feat" / "meta/clutternav.json").write_text(json.dumps(meta))
    (root / "ds_nodata" / "data/chunk-000/file-000.parquet").unlink()
    (root / "ds_eval").mkdir()
    (root / "ds_eval" / "config.json").write_text("{}")
    (root / "ds_eval" / "trials.jsonl").write_text("")
    out["ds_eval"] = root / "ds_eval"
    return out


def _listing(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


@pytest.mark.parametrize("argv, names", CASES, ids=[" ".join(a)[:70] for a, _ in CASES])
def test_bad_input_is_one_line_exit_2_nothing_written(argv, names, fixtures, tmp_path, capsys, monkeypatch):
    from twin.cli import main

    monkeypatch.delenv("CLUTTERNAV_YCB_DIR", raising=False)
    monkeypatch.chdir(tmp_path)
    subs = {"tmp": str(tmp_path), **{k: str(v) for k, v in fixtures.items()}}
    args = [a.format(**subs) for a in argv]
    inputs_before = {k: _listing(v) for k, v in fixtures.items() if v.is_dir()}
    assert main(args) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"clutternav {argv[0]}: error: ") and names.format(**subs) in lines[0], lines[0]
    assert "Traceback" not in err
    assert _listing(tmp_path) == set(), f"left behind: {_listing(tmp_path)}"
    assert {k: _listing(v) for k, v in fixtures.items() if v.is_dir()} == inputs_before


def counts() -> Counter[str]:
    return Counter(argv[0] for argv, _ in CASES)


if __name__ == "__main__":
    c = counts()
    print(f"{len(CASES)} invocations over {len(c)} sub-commands: "
          + ", ".join(f"{k} {v}" for k, v in sorted(c.items())))
    sys.exit(0)

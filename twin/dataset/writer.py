"""Write captured episodes (`twin.dataset.capture.Episode`) as one LeRobot v3 dataset.

The layout and the columns are in `twin.dataset.meta`. Every episode goes into the one data
file and the one video file (v3: many episodes per file; a dataset this project makes stays far
below LeRobot's 100 MB / 200 MB file sizes), its span given by ``dataset_from_index`` /
``dataset_to_index`` and ``from_timestamp`` / ``to_timestamp`` in ``meta/episodes``. The whole
folder is written into a staging folder beside ``out`` and renamed onto it at the end: an
interrupted or failed write leaves nothing at ``out`` (the staging folder is removed).

Stats (``meta/stats.json`` and each episode's ``stats/<feature>/<stat>``) are LeRobot's: per
feature ``min``, ``max``, ``mean``, ``std`` over frames (per element), ``count``; the colour
video's per channel on 0–1 (shape (3, 1, 1)).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from twin.dataset import meta as M
from twin.dataset.capture import Episode
from twin.dataset.frames import GRIPPER_NAMES, STATE_NAMES
from twin.errors import UsageError
from twin.rl.features import FEATURE_SETS


def task_text(scenario: str) -> str:
    """The episode's task (LeRobot's language field): one per scenario."""
    return f"remove objects from the {scenario} pile until the target is out"


def _fixed(values: np.ndarray) -> Any:
    """(K, ...) numbers as nested fixed-size Arrow lists."""
    import pyarrow as pa

    arr: Any = pa.array(np.ascontiguousarray(values).reshape(-1))
    for dim in reversed(values.shape[1:]):
        arr = pa.FixedSizeListArray.from_arrays(arr, int(dim))
    return arr


def _stats(x: np.ndarray) -> dict[str, list[Any]]:
    x = x.astype(np.float64)
    return {"min": x.min(0).tolist(), "max": x.max(0).tolist(), "mean": x.mean(0).tolist(),
            "std": x.std(0).tolist(), "count": [len(x)]}


def _image_stats(rgb: np.ndarray) -> dict[str, list[Any]]:
    x = rgb.reshape(-1, 3).astype(np.float64) / 255.0
    def chan(v: np.ndarray) -> list[Any]:
        return [[[float(c)]] for c in v]
    return {"min": chan(x.min(0)), "max": chan(x.max(0)), "mean": chan(x.mean(0)), "std": chan(x.std(0)),
            "count": [len(rgb)]}


def features(h: int, w: int, fps: int) -> dict[str, dict[str, Any]]:
    """LeRobot's ``features`` of this dataset."""
    return {
        "observation.state": {"dtype": "float32", "shape": [7], "names": list(STATE_NAMES)},
        "action": {"dtype": "float32", "shape": [7], "names": list(STATE_NAMES)},
        "observation.gripper": {"dtype": "float32", "shape": [3], "names": list(GRIPPER_NAMES)},
        M.DEPTH_KEY: {"dtype": "uint16", "shape": [h, w], "names": ["height", "width"], "info": {"unit": "mm"}},
        "observation.sim_time": {"dtype": "float64", "shape": [1], "names": None},
        M.VIDEO_KEY: {"dtype": "video", "shape": [h, w, 3], "names": ["height", "width", "channels"],
                      "info": {"video.height": h, "video.width": w, "video.codec": "h264", "video.pix_fmt": M_PIX,
                               "video.is_depth_map": False, "video.fps": fps, "video.channels": 3,
                               "has_audio": False}},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
    }


M_PIX = "yuv420p"


def _tables(episodes: list[Episode], fps: int) -> dict[str, Any]:
    import pyarrow as pa

    tasks = sorted({task_text(e.meta["scenario"]) for e in episodes})
    cols: dict[str, list[np.ndarray]] = {k: [] for k in ("state", "action", "gripper", "depth", "sim", "ts", "fi",
                                                          "ei", "ti")}
    eps: dict[str, list[Any]] = {k: [] for k in ("episode_index", "tasks", "length", "dataset_from_index",
                                                  "dataset_to_index", "from_ts", "to_ts", "stats")}
    start = 0
    for i, e in enumerate(episodes):
        f, k = e.frames, len(e.frames)
        if k == 0:
            raise UsageError(f"episode {i} ({e.meta['scenario']} seed {e.meta['scenario_seed']}) has no frames")
        for key, v in (("state", f.state), ("action", f.action), ("gripper", f.gripper), ("depth", f.depth_mm),
                       ("sim", f.sim_time), ("ts", np.arange(k, dtype=np.float32) / fps),
                       ("fi", np.arange(k)), ("ei", np.full(k, i)),
                       ("ti", np.full(k, tasks.index(task_text(e.meta["scenario"]))))):
            cols[key].append(np.asarray(v))
        eps["episode_index"].append(i)
        eps["tasks"].append([task_text(e.meta["scenario"])])
        eps["length"].append(k)
        eps["dataset_from_index"].append(start)
        eps["dataset_to_index"].append(start + k)
        eps["from_ts"].append(start / fps)
        eps["to_ts"].append((start + k) / fps)
        eps["stats"].append({"observation.state": _stats(f.state), "action": _stats(f.action),
                             "observation.gripper": _stats(f.gripper), M.VIDEO_KEY: _image_stats(f.rgb)})
        start += k
    cat = {k: np.concatenate(v) for k, v in cols.items()}
    n = len(cat["state"])
    data = pa.table({"observation.state": _fixed(cat["state"].astype(np.float32)),
                     "action": _fixed(cat["action"].astype(np.float32)),
                     "observation.gripper": _fixed(cat["gripper"].astype(np.float32)),
                     M.DEPTH_KEY: _fixed(cat["depth"].astype(np.uint16)),
                     "observation.sim_time": pa.array(cat["sim"].astype(np.float64)),
                     "timestamp": pa.array(cat["ts"].astype(np.float32)),
                     "frame_index": pa.array(cat["fi"].astype(np.int64)),
                     "episode_index": pa.array(cat["ei"].astype(np.int64)),
                     "index": pa.array(np.arange(n, dtype=np.int64)),
                     "task_index": pa.array(cat["ti"].astype(np.int64))})
    ep_cols: dict[str, Any] = {"episode_index": eps["episode_index"], "tasks": eps["tasks"], "length": eps["length"],
                               "data/chunk_index": [0] * len(episodes), "data/file_index": [0] * len(episodes),
                               "dataset_from_index": eps["dataset_from_index"],
                               "dataset_to_index": eps["dataset_to_index"],
                               f"videos/{M.VIDEO_KEY}/chunk_index": [0] * len(episodes),
                               f"videos/{M.VIDEO_KEY}/file_index": [0] * len(episodes),
                               f"videos/{M.VIDEO_KEY}/from_timestamp": eps["from_ts"],
                               f"videos/{M.VIDEO_KEY}/to_timestamp": eps["to_ts"],
                               "meta/episodes/chunk_index": [0] * len(episodes),
                               "meta/episodes/file_index": [0] * len(episodes)}
    for feat in eps["stats"][0]:
        for stat in ("min", "max", "mean", "std", "count"):
            ep_cols[f"stats/{feat}/{stat}"] = [json.loads(json.dumps(s[feat][stat])) for s in eps["stats"]]
    total = {"observation.state": _stats(cat["state"]), "action": _stats(cat["action"]),
             "observation.gripper": _stats(cat["gripper"]),
             M.VIDEO_KEY: _image_stats(np.concatenate([e.frames.rgb for e in episodes]))}
    return {"data": data, "episodes": pa.table(ep_cols), "tasks": tasks, "stats": total, "frames": n}


def _removals(episodes: list[Episode]) -> Any:
    import pyarrow as pa

    rows: dict[str, list[Any]] = {k: [] for k in ("episode_index", "step", "frame_index", "index", "slot", "object",
                                                  "target_slot", "success", "reason", "O_d", "D_total", "moved_far",
                                                  "source", "q", "influence", "score",
                                                  *(f"features.{fs}" for fs in FEATURE_SETS))}
    start = 0
    for i, e in enumerate(episodes):
        for r in e.removals:
            for key, v in (("episode_index", i), ("step", r.step), ("frame_index", r.frame), ("index", start + r.frame),
                           ("slot", r.slot), ("object", r.object), ("target_slot", r.target_slot),
                           ("success", r.success), ("reason", r.reason), ("O_d", r.moved),
                           ("D_total", r.disturbance_m), ("moved_far", r.moved_far), ("source", r.source),
                           ("q", r.scores["q"]), ("influence", r.scores["influence"]), ("score", r.scores["score"])):
                rows[key].append(v)
            for fs in FEATURE_SETS:
                rows[f"features.{fs}"].append(r.features[fs])
        start += len(e.frames)
    out: dict[str, Any] = {k: pa.array(v) for k, v in rows.items()
                           if k not in ("q", "influence", "score") and not k.startswith("features.")}
    for key in ("q", "influence", "score", *(f"features.{fs}" for fs in FEATURE_SETS)):
        vals = rows[key]
        out[key] = _fixed(np.stack(vals).astype(np.float32)) if vals else pa.array([], pa.list_(pa.float32()))
    return pa.table(out)


def write_dataset(episodes: list[Episode], out: Path, code_commit: str = "") -> dict[str, Any]:
    """Write ``episodes`` as a LeRobot v3 dataset at ``out`` (which must not exist yet); returns
    a summary (episodes, frames, bytes)."""
    import pyarrow.parquet as pq

    from twin.dataset.video import write_mp4

    if not episodes:
        raise UsageError("no episodes to write")
    fps_set = {float(e.meta["fps"]) for e in episodes}
    if len(fps_set) != 1 or not float(next(iter(fps_set))).is_integer():
        raise UsageError(f"the episodes must share one whole frame rate (LeRobot's fps is an integer), got "
                         f"{sorted(fps_set)}")
    fps = int(next(iter(fps_set)))
    hw = {e.frames.rgb.shape[1:3] for e in episodes}
    if len(hw) != 1:
        raise UsageError(f"the episodes' images differ in size: {sorted(hw)}")
    h, w = next(iter(hw))
    if out.exists():
        raise UsageError(f"--out {out} exists; give a new folder (nothing is written into an existing one)")
    out.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        t = _tables(episodes, fps)
        chunk = {"chunk_index": 0, "file_index": 0}
        paths = {"data": stage / M.DATA_PATH.format(**chunk), "episodes": stage / M.EPISODES_PATH.format(**chunk),
                 "video": stage / M.VIDEO_PATH.format(video_key=M.VIDEO_KEY, **chunk)}
        for p in (*paths.values(), stage / M.REMOVALS):
            p.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(t["data"], paths["data"], compression="zstd")
        pq.write_table(t["episodes"], paths["episodes"])
        write_mp4(paths["video"], np.concatenate([e.frames.rgb for e in episodes]), fps)
        pq.write_table(_tasks_table(t["tasks"]), stage / "meta/tasks.parquet")
        pq.write_table(_removals(episodes), stage / M.REMOVALS)
        ep_meta = []
        for i, e in enumerate(episodes):
            m = {k: v for k, v in e.meta.items() if k != "episode_index"}
            if e.sidecar is not None:
                side = M.SIDECAR.format(episode_index=i)
                (stage / side).parent.mkdir(parents=True, exist_ok=True)
                np.savez_compressed(stage / side, model=np.frombuffer(e.sidecar.model, np.uint8),
                                    states=np.stack(e.sidecar.states) if e.sidecar.states else np.zeros((0, 0)),
                                    removed=np.array(json.dumps(e.sidecar.removed)),
                                    rig=np.array(json.dumps(e.sidecar.rig)))
                m["sidecar"] = side
            ep_meta.append({"episode_index": i, **m})
        n_max = len(episodes[0].removals[0].features["paper"]) if any(e.removals for e in episodes) else 40
        _json(stage / "meta/clutternav.json", {"format": M.FORMAT, "n_max": n_max,
                                              "feature_sets": {k: list(v) for k, v in FEATURE_SETS.items()},
                                              "image_hw": [int(h), int(w)], "episodes": ep_meta,
                                              "code_commit": code_commit})
        _json(stage / "meta/stats.json", t["stats"])
        _json(stage / "meta/info.json", {
            "codebase_version": M.CODEBASE_VERSION, "robot_type": M.ROBOT_TYPE, "total_episodes": len(episodes),
            "total_frames": t["frames"], "total_tasks": len(t["tasks"]), "chunks_size": 1000,
            "data_files_size_in_mb": 100, "video_files_size_in_mb": 200, "fps": fps,
            "splits": {"train": f"0:{len(episodes)}"}, "data_path": M.DATA_PATH, "video_path": M.VIDEO_PATH,
            "features": features(int(h), int(w), fps)})
        os.rename(stage, out)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    return {"out": str(out), "episodes": len(episodes), "frames": t["frames"],
            "removals": sum(len(e.removals) for e in episodes), "bytes": size}


def _tasks_table(tasks: list[str]) -> Any:
    """``meta/tasks.parquet`` as LeRobot writes it with pandas: a ``task_index`` column, the task
    text as the frame's index (pandas' schema metadata names it), so `pandas.read_parquet` gives
    LeRobot's table."""
    import pyarrow as pa

    pandas_meta = {"index_columns": ["__index_level_0__"],
                   "column_indexes": [{"name": None, "field_name": None, "pandas_type": "unicode",
                                       "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
                   "columns": [{"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
                                "numpy_type": "int64", "metadata": None},
                               {"name": None, "field_name": "__index_level_0__", "pandas_type": "unicode",
                                "numpy_type": "object", "metadata": None}],
                   "creator": {"library": "pyarrow", "version": pa.__version__}, "pandas_version": "2.2.3"}
    table = pa.table({"task_index": pa.array(range(len(tasks)), pa.int64()), "__index_level_0__": pa.array(tasks)})
    return table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})


def _json(path: Path, data: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")

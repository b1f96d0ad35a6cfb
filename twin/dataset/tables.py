"""The tables of a dataset (`twin.dataset.meta`): frames, episodes, tasks, removals, stats.

Arrays of K rows become nested fixed-size Arrow lists (``observation.state`` (K, 7) →
``fixed_size_list<float>[7]``, ``observation.depth`` (K, H, W) → lists of lists), which
LeRobot's loader reads as ``Sequence`` / ``Array2D`` features. Stats are LeRobot's: per feature
``min``, ``max``, ``mean``, ``std`` over frames (per element) and ``count``; the colour video's per
channel on 0–1, shaped (3, 1, 1).
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from twin.dataset import meta as M
from twin.dataset.capture import Episode
from twin.dataset.frames import GRIPPER_NAMES, STATE_NAMES
from twin.dataset.video import PIX_FMT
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
                      "info": {"video.height": h, "video.width": w, "video.codec": "h264", "video.pix_fmt": PIX_FMT,
                               "video.is_depth_map": False, "video.fps": fps, "video.channels": 3,
                               "has_audio": False}},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
    }



def tables(episodes: list[Episode], fps: int) -> dict[str, Any]:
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


def removals(episodes: list[Episode]) -> Any:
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


def tasks_table(tasks: list[str]) -> Any:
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

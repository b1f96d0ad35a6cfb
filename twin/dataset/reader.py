"""Read a dataset written by `twin.dataset.writer` back into episodes, checking it first.

`open_dataset` checks, before anything is decoded, and refuses with one line (`DataError` /
`UsageError`) naming the file and what is wrong: a missing folder; a folder that is not a LeRobot
dataset (no ``meta/info.json``; an evaluation folder, which holds no episode recordings, is
named as such); another format version (``codebase_version`` other than v3.0, or another
``meta/clutternav.json`` format); a feature set whose columns differ from this code's; a
missing data, episodes or video file; a data file without a column the features name, or
whose frame count differs from the metadata's.

`read_episodes` then gives every episode back as a `twin.dataset.capture.Episode` (the colour
frames decoded from the MP4, the depth exact from the Parquet, the removals and the sidecar).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from twin.dataset import meta as M
from twin.dataset.capture import Episode, Removal, Sidecar
from twin.dataset.frames import Frames
from twin.errors import DataError
from twin.io import check_dir
from twin.rl.features import FEATURE_SETS
from twin.schema import read_json


@dataclass
class Dataset:
    """An opened (checked) dataset: its folder, ``info.json`` and ``clutternav.json``."""

    root: Path
    info: dict[str, Any]
    clutternav: dict[str, Any]

    def path(self, template: str, **keys: Any) -> Path:
        return self.root / template.format(chunk_index=0, file_index=0, **keys)


def open_dataset(root: Path | str, what: str = "dataset") -> Dataset:
    """``root`` checked (see the module docstring)."""
    root = check_dir(root, what)
    info_path = root / "meta/info.json"
    if not info_path.is_file():
        if (root / "trials.jsonl").is_file() or (root / "config.json").is_file():
            raise DataError(f"{what} {root} is an evaluation folder: it holds no episode recordings "
                            "(run the evaluation with --dataset DIR to record them)")
        raise DataError(f"{what} {root} is not a LeRobot dataset: meta/info.json is missing")
    info = M.INFO.read(read_json(info_path), str(info_path))
    cn_path = root / "meta/clutternav.json"
    if not cn_path.is_file():
        raise DataError(f"{what} {root} is a LeRobot dataset but not a ClutterNav one: meta/clutternav.json is missing")
    cn = M.CLUTTERNAV.read(read_json(cn_path), str(cn_path))
    for fs, cols in FEATURE_SETS.items():
        have = cn["feature_sets"].get(fs)
        if have is None or list(have) != list(cols):
            raise DataError(f"{cn_path}: the columns of feature set {fs!r} differ from this code's "
                            f"({len(have or ())} vs {len(cols)}): a dataset of another feature version")
    ds = Dataset(root, info, cn)
    if len(cn["episodes"]) != info["total_episodes"]:
        raise DataError(f"{cn_path}: {len(cn['episodes'])} episodes, info.json says {info['total_episodes']}")
    for p in (ds.path(M.DATA_PATH), ds.path(M.EPISODES_PATH), root / M.REMOVALS):
        if not p.is_file():
            raise DataError(f"{what} {root}: {p.relative_to(root)} is missing")
    for key, ft in info["features"].items():
        if ft.get("dtype") == "video" and not ds.path(M.VIDEO_PATH, video_key=key).is_file():
            raise DataError(f"{what} {root}: the video {ds.path(M.VIDEO_PATH, video_key=key).relative_to(root)} "
                            "is missing")
    for e in cn["episodes"]:
        if e.get("sidecar") and not (root / e["sidecar"]).is_file():
            raise DataError(f"{what} {root}: the sidecar {e['sidecar']} of episode {e['episode_index']} is missing")
    return ds


def _parquet(path: Path) -> Any:
    import pyarrow.parquet as pq

    try:
        return pq.read_table(path)
    except Exception as exc:  # pyarrow raises several kinds for a damaged file
        raise DataError(f"{path}: not a readable Parquet file ({type(exc).__name__})") from None


def _array(table: Any, col: str, where: Path, shape: tuple[int, ...], dtype: Any) -> np.ndarray:
    if col not in table.column_names:
        raise DataError(f"{where}: column {col!r} is missing")
    import pyarrow as pa

    flat = table.column(col).combine_chunks()
    while pa.types.is_fixed_size_list(flat.type) or pa.types.is_list(flat.type):
        flat = flat.flatten()
    arr = np.asarray(flat.to_numpy(zero_copy_only=False), dtype=dtype)
    try:
        return arr.reshape(len(table), *shape)
    except ValueError:
        raise DataError(f"{where}: column {col!r} does not hold {len(table)} rows of shape {shape}") from None


def read_episodes(ds: Dataset) -> list[Episode]:
    """Every episode of ``ds`` (see the module docstring)."""
    from twin.dataset.video import read_mp4

    data_path = ds.path(M.DATA_PATH)
    data = _parquet(data_path)
    if len(data) != ds.info["total_frames"]:
        raise DataError(f"{data_path}: {len(data)} frames, info.json says {ds.info['total_frames']}")
    h, w = ds.clutternav["image_hw"]
    cols = {"state": ("observation.state", (7,), np.float32), "action": ("action", (7,), np.float32),
            "gripper": ("observation.gripper", (3,), np.float32), "depth": (M.DEPTH_KEY, (h, w), np.uint16),
            "sim": ("observation.sim_time", (), np.float64), "ep": ("episode_index", (), np.int64),
            "fi": ("frame_index", (), np.int64)}
    arr = {k: _array(data, c, data_path, s, t) for k, (c, s, t) in cols.items()}
    rgb = read_mp4(ds.path(M.VIDEO_PATH, video_key=M.VIDEO_KEY), 0, len(data))
    if rgb.shape[1:3] != (h, w):
        raise DataError(f"{ds.path(M.VIDEO_PATH, video_key=M.VIDEO_KEY)}: frames of {rgb.shape[1:3]}, the metadata "
                        f"says {h}×{w}")
    rem = _parquet(ds.root / M.REMOVALS)
    n_max = int(ds.clutternav["n_max"])
    feats = {fs: _array(rem, f"features.{fs}", ds.root / M.REMOVALS, (n_max, len(cols_) + 1), np.float32)
             for fs, cols_ in FEATURE_SETS.items()}
    scores = {k: _array(rem, k, ds.root / M.REMOVALS, (n_max,), np.float32) for k in ("q", "influence", "score")}
    rows = rem.drop_columns([c for c in rem.column_names if c.startswith("features.") or c in scores]).to_pylist()
    out = []
    for e in ds.clutternav["episodes"]:
        i = int(e["episode_index"])
        sel = arr["ep"] == i
        if not sel.any():
            raise DataError(f"{data_path}: episode {i} has no frames")
        frames = Frames(arr["state"][sel], arr["action"][sel], arr["gripper"][sel], rgb[sel], arr["depth"][sel],
                        arr["sim"][sel])
        removals = [Removal(step=r["step"], frame=r["frame_index"], slot=r["slot"], object=r["object"],
                            target_slot=r["target_slot"], success=r["success"], reason=r["reason"], moved=r["O_d"],
                            disturbance_m=r["D_total"], moved_far=r["moved_far"], source=r["source"],
                            scores={k: v[j] for k, v in scores.items()}, features={k: v[j] for k, v in feats.items()})
                    for j, r in enumerate(rows) if r["episode_index"] == i]
        out.append(Episode(dict(e), frames, removals, _sidecar(ds.root / e["sidecar"]) if e.get("sidecar") else None))
    return out


def _sidecar(path: Path) -> Sidecar:
    try:
        with np.load(path, allow_pickle=False) as z:
            return Sidecar(model=z["model"].tobytes(), states=list(z["states"]),
                           removed=json.loads(str(z["removed"])), rig=json.loads(str(z["rig"])))
    except (OSError, ValueError, KeyError, json.JSONDecodeError) as exc:
        raise DataError(f"{path}: not a readable replay sidecar ({type(exc).__name__})") from None

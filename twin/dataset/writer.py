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
from twin.dataset.tables import features, removals, tables, tasks_table
from twin.errors import UsageError
from twin.io import write_error
from twin.rl.features import FEATURE_SETS


def write_dataset(episodes: list[Episode], out: Path, code_commit: str | None = None) -> dict[str, Any]:
    """Write ``episodes`` as a LeRobot v3 dataset at ``out`` (which must not exist yet); returns
    a summary (episodes, frames, bytes). ``code_commit``: the code that made them (default: this
    checkout's, `twin.provenance.code_commit`), recorded for every writer alike."""
    if code_commit is None:
        from twin.provenance import code_commit as checkout_commit

        code_commit = checkout_commit()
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
        t = tables(episodes, fps)
        chunk = {"chunk_index": 0, "file_index": 0}
        paths = {"data": stage / M.DATA_PATH.format(**chunk), "episodes": stage / M.EPISODES_PATH.format(**chunk),
                 "video": stage / M.VIDEO_PATH.format(video_key=M.VIDEO_KEY, **chunk)}
        for p in (*paths.values(), stage / M.REMOVALS):
            p.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(t["data"], paths["data"], compression="zstd")
        pq.write_table(t["episodes"], paths["episodes"])
        write_mp4(paths["video"], np.concatenate([e.frames.rgb for e in episodes]), fps)
        pq.write_table(tasks_table(t["tasks"]), stage / "meta/tasks.parquet")
        pq.write_table(removals(episodes), stage / M.REMOVALS)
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
    except OSError as exc:  # a full disk mid-way: nothing of the dataset stays
        shutil.rmtree(stage, ignore_errors=True)
        raise write_error(out, exc) from None
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    return {"out": str(out), "episodes": len(episodes), "frames": t["frames"],
            "removals": sum(len(e.removals) for e in episodes), "bytes": size}


def _json(path: Path, data: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")

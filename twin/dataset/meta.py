"""The dataset's layout and metadata formats (LeRobot v3 plus ClutterNav's own meta files).

Layout (``DIR``; LeRobot's v3.0 names — `info.json` ``codebase_version`` "v3.0")::

    meta/info.json                                 fps, features, counts, path templates
    meta/stats.json                                per feature: min, max, mean, std, count
    meta/tasks.parquet                             one row per task (index: the task text)
    meta/episodes/chunk-000/file-000.parquet       one row per episode: its span in the data
                                                   and video files, its length, its tasks, stats
    data/chunk-000/file-000.parquet                one row per frame, many episodes per file
    videos/observation.images.overhead/chunk-000/file-000.mp4   the colour frames, many episodes
    meta/clutternav.json                           format `FORMAT`: n_max, the columns of every
                                                   feature set, the cell kinds, per-episode meta
    meta/clutternav/removals.parquet               one row per removal (`twin.dataset.capture.Removal`)
    meta/clutternav/sim/episode_XXXXXX.npz         a twin episode's replay sidecar

Per frame (``data``): ``observation.state`` (7: six joints in rad, finger A 0–1),
``action`` (7: the commanded joints, the gripper's position request), ``observation.gripper``
(3), ``observation.depth`` (H, W) uint16 mm, ``observation.sim_time`` s, and LeRobot's
``timestamp`` (k / fps s), ``frame_index``, ``episode_index``, ``index``, ``task_index``;
``observation.images.overhead`` lives in the MP4.
"""

from __future__ import annotations

from twin.schema import Schema, dict_of, integer, list_of, number, text

CODEBASE_VERSION = "v3.0"
FORMAT = "clutternav-dataset/1"
CHUNK = "chunk-{chunk_index:03d}/file-{file_index:03d}"
DATA_PATH = "data/" + CHUNK + ".parquet"
VIDEO_PATH = "videos/{video_key}/" + CHUNK + ".mp4"
EPISODES_PATH = "meta/episodes/" + CHUNK + ".parquet"
VIDEO_KEY = "observation.images.overhead"
DEPTH_KEY = "observation.depth"
REMOVALS = "meta/clutternav/removals.parquet"
SIDECAR = "meta/clutternav/sim/episode_{episode_index:06d}.npz"
ROBOT_TYPE = "ur5e_robotiq_3f"

INFO = Schema("LeRobot info.json", {
    "codebase_version": text((CODEBASE_VERSION,)),
    "fps": integer(1, 1000),
    "features": dict_of(dict_of()),
    "total_episodes": integer(0), "total_frames": integer(0), "total_tasks": integer(0),
    "chunks_size": integer(1), "data_files_size_in_mb": integer(1), "video_files_size_in_mb": integer(1),
    "data_path": text(non_empty=True), "video_path": text(non_empty=True),
    "robot_type": text(), "splits": dict_of(text()),
}, required=frozenset({"codebase_version", "fps", "features", "total_episodes", "total_frames", "data_path",
                       "video_path"}), open=True)

EPISODE_META = Schema("episode meta", {
    "episode_index": integer(0), "scenario": text(non_empty=True), "scenario_seed": integer(),
    "target": text(), "policy": text(), "mode": text(("physical",)), "observation": text(("truth", "perception")),
    "source": text(("twin", "emulated", "real")), "fps": number(0.1, 1000), "record": dict_of(),
    "objects": integer(1), "physics": dict_of(), "sidecar": text(),
}, required=frozenset({"episode_index", "scenario", "scenario_seed", "source", "record"}), open=True)

CLUTTERNAV = Schema("ClutterNav dataset meta", {
    "format": text((FORMAT,)),
    "n_max": integer(1, 1000),
    "feature_sets": dict_of(list_of(text())),
    "image_hw": list_of(integer(2, 4096), 2, 2),
    "episodes": list_of(EPISODE_META.check),
    "code_commit": text(),
}, required=frozenset({"format", "n_max", "feature_sets", "image_hw", "episodes"}))

"""`clutternav run --dataset`: an episode of the emulated cell, through the real drivers (ur_rtde,
pymodbus) on loopback, written as a LeRobot v3 dataset from the robot side
(`hardware.episode.dataset_capture`), read back by the same reader as the twin's episodes, and
accepted by `train --from-dataset`.

One episode (pyramid seed 0 on the mild offset cell, seed 3 — `emulate --physics-offsets 3` —
the geometric policy, one removal, the emulator at 2.5× real time: ~16 s) is run once for the
module.
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest
from loopback import free_port, fresh_host
from requires import require

from hardware.emulate.twin_server import TwinServerConfig, TwinServerProcess
from twin.cli import main
from twin.sim.offsets import PhysicsOffsets, offset_cell

require("rtde_control")

FACTOR = 2.5  # sim seconds per wall second in the emulator
CELL = offset_cell("mild", 3)  # the emulated cell plays a "real" one whose physics differ (`emulate --physics-offsets`)
DATA = Path(__file__).parent / "data" / "dataset_offset"


def _cli(*argv: str) -> tuple[int, dict]:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(list(argv))
    return code, (json.loads(buf.getvalue()) if code == 0 else {})


def _truth_features(host: str, state: int) -> np.ndarray:
    """The emulated pile's true boxes now, as the first observation's features in truth mode
    (the test's reference; the run itself never sees this)."""
    from hardware.emulate.twin_state import TwinStateClient
    from twin.rl.features import N_MAX, state_from_boxes
    from twin.rl.observe import truth_observation
    from twin.sim.physics import TABLE_TOP_Z

    with TwinStateClient(host, state) as client:
        info = client.info()
        boxes, removed, _ = client.boxes()
    obs = truth_observation(list(info["objects"]), {b.name: b for b in boxes}, removed, str(info["target"]), N_MAX)
    return state_from_boxes(obs.boxes, TABLE_TOP_Z, "paper")


def _episode(tmp: Path, *extra: str, physics: PhysicsOffsets | None = None) -> tuple[dict, np.ndarray]:
    host = fresh_host()
    modbus, state = free_port(host), free_port(host)
    cfg = TwinServerConfig("pyramid", 0, host=host, modbus_port=modbus, state_port=state, realtime_factor=FACTOR,
                           physics=physics)
    with TwinServerProcess(cfg):
        truth = _truth_features(host, state)
        code, out = _cli("run", "--robot", host, "--gripper", host, "--gripper-port", str(modbus), "--state-port",
                         str(state), "--camera", "twin", "--policy", "geometric", "--max-steps", "1", "--json",
                         "--dataset", str(tmp / "ds"), *extra)
    assert code == 0
    return out, truth


@pytest.fixture(scope="module")
def episode(tmp_path_factory: pytest.TempPathFactory):
    tmp = tmp_path_factory.mktemp("run_ds")
    out, truth = _episode(tmp, "--rtde-log", str(tmp / "rtde.csv"), physics=CELL)
    return out, tmp, truth


def test_run_dataset_holds_the_runs_removals_and_the_rtde_joints(episode):
    from hardware.episode.identify import read_rtde_csv
    from twin.dataset.reader import open_dataset, read_episodes

    out, tmp, truth = episode
    code, ins = _cli("dataset", "inspect", str(tmp / "ds"), "--json")
    assert code == 0
    row = ins["per_episode"][0]
    steps = out["steps"]
    assert ins["episodes"] == 1 and row["source"] == "emulated" and not row["sidecar"]
    assert row["removals"] == len(steps) == 1
    assert row["successes"] == sum(s["outcome"]["success"] for s in steps) == out["removals"]
    assert row["D_total_m"] == pytest.approx(out["disturbance_m"], abs=1e-4)
    (ep,) = read_episodes(open_dataset(tmp / "ds"))
    assert ep.meta["colour"] is False and ep.meta["objects"] == 30  # the emulator's camera: depth only
    assert ep.meta["physics"] == CELL.to_json()  # the emulator's record of its offset cell
    r = ep.removals[0]
    assert (r.object, r.slot, r.reason) == (steps[0]["object"], steps[0]["slot"], steps[0]["outcome"]["outcome"])
    assert r.source == "emulated" and r.features["paper"][r.slot, -1] == 1.0  # the chosen slot is a valid one
    # truth mode (the default with --camera twin): the features are the true boxes', slot for slot
    assert np.allclose(r.features["paper"], truth, atol=2e-3)
    f = ep.frames
    # 2 frames per second of robot time, measured on the cell's clock (wall × the realtime factor)
    # (a frame is never early; on a loaded machine one may be late — the sampling thread waits for
    # the GIL and two socket reads — and the next is back on its own schedule, so lateness never
    # accumulates: three frames in four are within one period)
    k = np.arange(len(f))
    late = f.sim_time - k / 2.0
    assert len(f) >= 10 and np.all(late >= -1e-3), f.sim_time
    assert abs(np.median(np.diff(f.sim_time)) - 0.5) < 0.05, f.sim_time
    assert np.mean(late < 0.5) >= 0.75 and late.max() < 5.0, late
    # every frame's joints (actual, commanded) lie on ur_rtde's own recording of the controller's stream
    log = read_rtde_csv(tmp / "rtde.csv")
    for mine, stream in ((f.state[:, :6], log.actual), (f.action[:, :6], log.target)):
        gap = np.min(np.linalg.norm(mine[:, None, :].astype(float) - stream[None, :, :], axis=2), axis=1)
        assert gap.max() < 0.02, gap  # rad: a controller period of travel, float32; a wrong joint order is ~1
    assert np.ptp(f.state[:, 0]) > 0.5  # the arm moved while it was sampled
    # the gripper closed on the object (Modbus status) and the depth is the emulated camera's, in mm
    assert f.gripper[:, 2].max() == 1.0 and f.gripper[:, 0].max() > 0.2
    assert f.depth_mm.shape[1:] == (48, 64) and 300 < np.median(f.depth_mm[-1]) < 3000
    assert f.rgb.max() == 0  # no colour stream: black frames, as the meta says


@pytest.mark.slow
def test_perception_run_dataset_keeps_the_perceived_boxes_not_the_truth(tmp_path):
    """~20 s: a second emulated episode, in perception mode."""
    from twin.dataset.reader import open_dataset, read_episodes

    out, truth = _episode(tmp_path, "--source", "perception")
    (ep,) = read_episodes(open_dataset(tmp_path / "ds"))
    assert ep.meta["observation"] == "perception" and ep.meta["source"] == "emulated"
    feats = ep.removals[0].features["paper"]
    valid = feats[feats[:, -1] == 1.0]
    assert 10 <= len(valid) <= 40  # the camera sees most of the 30-object pile
    def rows(m: np.ndarray) -> np.ndarray:
        m = m[m[:, -1] == 1.0]
        return m[np.lexsort(m.T[::-1])]
    a, b = rows(feats), rows(truth)
    assert a.shape != b.shape or not np.allclose(a, b, atol=2e-3)  # not the true boxes in another order
    assert ep.removals[0].success == out["steps"][0]["outcome"]["success"]


def test_train_from_dataset_accepts_a_run_dataset(episode, tmp_path):
    out, tmp, _ = episode
    code, res = _cli("train", "--from-dataset", f"{tmp / 'ds'},{DATA}", "--epochs", "2", "--threads", "1",
                     "--out", str(tmp_path / "c.pt"), "--json")
    assert code == 0
    committed = len(json.loads((DATA / "meta/clutternav.json").read_text())["episodes"])
    assert res["episodes"] == committed + 1 and Path(res["weights"]).exists()
    assert res["removals"] == out["attempts"] + _removals(DATA)
    # the tuned critic's record is its own; the start critic's is kept apart, under "start"
    from policies.weights import load_critic, shipped_weights

    _, meta = load_critic(Path(res["weights"]))
    _, start = load_critic(shipped_weights("physical"))
    assert meta.extra["trained_on"] == "logged physical removals" and meta.extra["removals"] == res["removals"]
    assert meta.extra["start"]["extra"] == start.extra and meta.extra["start"]["command"] == start.command
    assert "label_folders" in start.extra and not {"label_folders", "labels_sha256", "labels"} & set(meta.extra)


def _removals(root: Path) -> int:
    import pyarrow.parquet as pq

    return pq.read_metadata(root / "meta/clutternav/removals.parquet").num_rows


def test_images_are_resized_at_pixel_centres_and_depth_is_whole_millimetres():
    from hardware.episode.dataset_capture import depth_mm, resize_nearest

    rows = np.repeat(np.arange(480.0)[:, None], 640, axis=1)  # each pixel holds its row index
    out = resize_nearest(np.stack([rows, rows], axis=2))  # (H, W, C) too
    assert out.shape == (48, 64, 2) and np.array_equal(out[:, 0, 0], 10 * np.arange(48) + 5)
    cols = np.repeat(np.arange(640.0)[None, :], 480, axis=0)
    assert np.array_equal(resize_nearest(cols)[0], 10 * np.arange(64) + 5)
    mm = depth_mm(np.array([np.nan, np.inf, 0.5004, 1.2506, 70.0]))
    assert mm.dtype == np.uint16 and mm.tolist() == [0, 0, 500, 1251, 65535]

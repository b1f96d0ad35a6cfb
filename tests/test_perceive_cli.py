"""`clutternav perceive`: JSON fields, the Rerun recording, bad input -> exit 2."""

from __future__ import annotations

import contextlib
import io
import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from twin.cli import main
from twin.viz import read_recording


@pytest.fixture(scope="module")
def stack_run(tmp_path_factory):
    """One run on the quick stack scenario, with --json and --rrd; returns (result, rrd)."""
    rrd = tmp_path_factory.mktemp("perceive") / "stack.rrd"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):  # the --json record goes through twin.stdout
        code = main(["perceive", "--scenario", "stack", "--seed", "0", "--json", "--rrd", str(rrd)])
    assert code == 0
    return json.loads(out.getvalue()), rrd


def test_json_has_detections_metrics_and_time(stack_run):
    out, _ = stack_run
    assert out["scenario"] == "stack" and out["seed"] == 0 and out["noise"] is False
    assert out["detections"], "the top of the stack is in plain view"
    for d in out["detections"]:
        assert len(d["pos"]) == 3 and len(d["size"]) == 3 and isinstance(d["yaw"], float)
        assert all(0.06 < s < 0.1 for s in d["size"])
    m = out["metrics"]
    for k in ("recall", "precision", "centroid_error_median_m", "size_error_median_m"):
        assert k in m
    assert m["recall"] == 1.0 and m["centroid_error_median_m"] < 0.01
    assert out["wall_time_s"] > 0
    assert set(out["timings_ms"]) >= {"render", "cloud", "normals", "segment", "boxes",
                                      "features", "total"}
    # The top of the stack: the detection nearest the top lies ~10 boxes above the table.
    top = max(out["detections"], key=lambda d: d["pos"][2])
    assert top["pos"][2] - out["table_z"] > 0.6


def test_recording_holds_depth_points_and_both_box_sets(stack_run):
    _, rrd = stack_run
    rec = read_recording(rrd)
    assert "DepthImage:buffer" in rec.components("/perception/camera/image/depth")
    assert "Pinhole:image_from_camera" in rec.components("/perception/camera/image")
    assert {"Points3D:positions", "Points3D:class_ids"} <= rec.components("/perception/points")
    assert "Boxes3D:centers" in rec.components("/perception/detections")
    assert "Boxes3D:centers" in rec.components("/perception/truth")
    assert any(e.startswith("/twin") for e in rec.entities)  # the scene itself


def test_noise_and_text_output(capsys):
    assert main(["perceive", "--scenario", "stack", "--seed", "1", "--noise"]) == 0
    text = capsys.readouterr().out
    assert "noise on" in text and "recall" in text and "stride 1" in text


@pytest.mark.parametrize("argv, message", [
    (["--scenario", "nope"], "unknown scenario"),
    (["--scenario", "stack", "--objects", "0"], "objects"),
    (["--scenario", "stack", "--stride", "0"], "stride"),
    (["--scenario", "stack", "--rrd", "/no/such/folder/x.rrd"], "does not exist"),
    (["--scenario", "stack", "--rrd", "out.txt"], ".rrd"),
])
def test_bad_input_exits_2_with_one_line(capsys, argv, message):
    assert main(["perceive", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err


def test_missing_scenario_is_an_argparse_error(capsys):
    assert main(["perceive"]) == 2
    assert "--scenario" in capsys.readouterr().err


def test_same_seed_same_detections(capsys):
    runs = []
    for _ in range(2):
        assert main(["perceive", "--scenario", "stack", "--seed", "2", "--json"]) == 0
        runs.append(json.loads(capsys.readouterr().out)["detections"])
    np.testing.assert_array_equal([d["pos"] for d in runs[0]], [d["pos"] for d in runs[1]])

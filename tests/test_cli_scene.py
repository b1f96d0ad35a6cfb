"""`clutternav scene`: JSON fields, the Rerun recording, bad input → one line, exit 2, no file."""

from __future__ import annotations

import json

import pytest

from twin.cli import main


def test_scene_json_fields(capsys):
    assert main(["scene", "--scenario", "stack", "--seed", "4", "--no-robot", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("scenario", "seed", "target", "settled", "settle_time_s", "table_height", "objects"):
        assert key in out
    assert out["scenario"] == "stack" and out["seed"] == 4 and out["settled"] is True
    assert out["table_height"] == pytest.approx(-0.30)
    assert len(out["objects"]) == 10
    o = out["objects"][0]
    assert set(o) >= {"name", "size", "pos", "quat"} and len(o["size"]) == 3 and len(o["quat"]) == 4


def test_scene_recording_is_written_and_readable(tmp_path):
    from twin.viz import read_recording

    rrd = tmp_path / "scene.rrd"
    assert main(["scene", "--scenario", "pyramid", "--seed", "0", "--rrd", str(rrd)]) == 0
    contents = read_recording(rrd)
    assert "sim_time" in contents.timelines
    assert any("box_29" in e for e in contents.entities)
    assert any("ur5e" in e for e in contents.entities)


@pytest.mark.parametrize("args, message", [
    (["--scenario", "heap"], "unknown scenario 'heap'; allowed: clutter, pyramid, stack, wall"),
    (["--scenario", "pyramid", "--objects", "12"], "supports 30..30 objects, got 12"),
    (["--scenario", "stack", "--objects", "99"], "supports 1..12 objects, got 99"),
    (["--scenario", "stack", "--target", "box_77"], "unknown target 'box_77'"),
])
def test_bad_input_exits_2_with_one_line(capsys, args, message):
    assert main(["scene", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_unwritable_output_leaves_no_file(tmp_path, capsys):
    target = tmp_path / "missing_dir" / "s.rrd"
    assert main(["scene", "--scenario", "stack", "--rrd", str(target)]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not target.exists()
    wrong = tmp_path / "s.txt"
    assert main(["scene", "--scenario", "stack", "--rrd", str(wrong)]) == 2
    assert not wrong.exists()


def test_malformed_asset_is_a_clear_error(tmp_path, monkeypatch, capsys):
    import shutil
    from pathlib import Path

    src = Path(__file__).resolve().parents[1] / "assets"
    dst = tmp_path / "assets"
    shutil.copytree(src, dst)
    (dst / "ur5e" / "ur5e.xml").write_text("<mujoco><worldbody><body name='x'></worldbody></mujoco>")
    monkeypatch.setenv("CLUTTERNAV_ASSETS", str(dst))
    assert main(["scene", "--scenario", "stack"]) == 2
    err = capsys.readouterr().err
    assert "ur5e.xml is malformed" in err and "Traceback" not in err

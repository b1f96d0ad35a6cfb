"""Recordings people can look at: every kind carries a blueprint framed on the work cell, objects
that leave the cell are cleared (never drawn at the parking place), the decision view has its
score charts at every step, and `clutternav figures` draws the same numbers as PNG.

All checks read the written `.rrd` back from disk (no viewer involved)."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib.image as mpimg
import mujoco
import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from twin.cli import main
from twin.errors import UsageError
from twin.geometry.box import Box
from twin.sim.scenarios import make_scenario
from twin.viz import CELL, KINDS, DecisionStep, MujocoLogger, Recorder, log_decision, read_recording
from twin.viz.decision_log import CHART_PATHS, ramp
from twin.viz.framing import EYE_POSITION, LOOK_TARGET
from twin.viz.readback import read_blueprint
from twin.viz.recording import SceneRecording

pytestmark = pytest.mark.usefixtures("strict_rerun")  # tests/conftest.py


def spatial_positions(path: Path) -> np.ndarray:
    rec = read_recording(path)
    parts = [rec.positions(c) for c in ("Transform3D:translation", "Boxes3D:centers", "Points3D:positions")]
    return np.concatenate(parts)


def decision(step: int, n: int = 5, chosen: int = 1, target: int | None = 3) -> DecisionStep:
    rng = np.random.default_rng(step)
    return DecisionStep(step, tuple(f"box_{k:02d}" for k in range(n)), tuple(range(n)), rng.normal(size=n),
                        rng.normal(scale=0.1, size=n), rng.uniform(0, 2, n), chosen, target, 0.5 + step)


def boxes_for(step: DecisionStep) -> list[Box]:
    return [Box(name, np.array([0.45 + 0.06 * k, 0.0, -0.28]), np.array([0.05, 0.05, 0.04]))
            for k, name in enumerate(step.labels)]


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_stores_a_blueprint_framed_on_the_cell(tmp_path: Path, kind: str):
    from twin.viz import recording_blueprint

    path = tmp_path / f"{kind}.rrd"
    with Recorder(path, blueprint=recording_blueprint(kind)) as rec:
        rec.stream.log("twin/marker", rr.Points3D([[0.5, 0.0, -0.3]]))
    views = read_blueprint(path)
    spatial = [v for v in views if v.kind == "3D"]
    assert spatial, f"{kind}: no 3-D view in {views}"
    for v in spatial:
        assert v.position == pytest.approx(EYE_POSITION, abs=1e-6)
        assert v.look_target == pytest.approx(LOOK_TARGET, abs=1e-6)
        assert CELL.contains(np.array([v.look_target])).all()
    kinds = {v.kind for v in views}
    if kind == "run":
        assert sorted(v.origin for v in spatial) == ["/real", "/twin"]
        assert {"TimeSeries", "TextLog"} <= kinds
    if kind == "demo":
        charts = {v.origin for v in views if v.kind == "BarChart"}
        assert charts == {f"/decision/charts/{p}" for p in CHART_PATHS.values()}
        assert {"2D", "TextDocument", "TimeSeries"} <= kinds
    if kind == "perceive":
        assert "2D" in kinds


def test_unknown_blueprint_kind_is_refused():
    from twin.viz import recording_blueprint

    with pytest.raises(UsageError, match="blueprint kind must be one of scene, remove"):
        recording_blueprint("eval")


def test_deleted_objects_are_cleared_and_come_back_on_restore(tmp_path: Path):
    sc = make_scenario("stack", 0, 3, with_robot=False)
    scene = sc.scene
    path = tmp_path / "removal.rrd"
    victim = scene.object_names[-1]
    with SceneRecording(scene, path) as rec:
        snap = scene.snapshot()
        scene.step(50)
        scene.delete(victim)  # parked at x >= 10 m, z = -5 m
        scene.step(50)
        t_gone = scene.time
        scene.restore(snap)
        rec.log_now()
    contents = read_recording(path)
    pos = spatial_positions(path)
    assert CELL.contains(pos).all(), pos[~CELL.contains(pos)]
    body = f"/twin/{victim}"
    assert "Clear:is_recursive" in contents.components(body)
    geoms = [e for e in contents.entities if e.startswith(body + "/")]
    assert geoms and all("Clear:is_recursive" in contents.components(g) for g in geoms)
    assert all("Boxes3D:half_sizes" in contents.temporal_components[g] for g in geoms)  # re-drawable
    poses = contents.poses(body)
    assert poses.t[-1] == pytest.approx(scene.time) and poses.t[-1] < t_gone  # drawn again after restore
    assert CELL.contains(poses.translation).all()


def test_bodies_never_inside_the_cell_are_never_drawn(tmp_path: Path):
    model = mujoco.MjModel.from_xml_string("""
    <mujoco><worldbody>
      <geom name="table" type="box" size="0.3 0.3 0.02" pos="0.4 0 -0.32"/>
      <body name="parked" pos="10 0 -5"><freejoint/><geom name="parked" type="box" size="0.02 0.02 0.02"/></body>
      <body name="here" pos="0.4 0 -0.28"><freejoint/><geom name="here" type="box" size="0.02 0.02 0.02"/></body>
    </worldbody></mujoco>""")
    data = mujoco.MjData(model)
    path = tmp_path / "real.rrd"
    with Recorder(path) as rec:
        logger = MujocoLogger(rec.stream, model, root="real", cell=CELL)
        assert logger.log_state(data) == 2  # the world body (table) and "here"; "parked" is not drawn
    contents = read_recording(path)
    assert not any(e.startswith("/real/parked") for e in contents.entities)
    assert "Boxes3D:half_sizes" in contents.components("/real/here/here")
    assert CELL.contains(spatial_positions(path)).all()


def test_decision_view_has_charts_boxes_and_legend_at_every_step(tmp_path: Path):
    steps = [decision(0), decision(1, n=4, chosen=2, target=2), decision(2, n=3, chosen=0, target=None)]
    path = tmp_path / "decisions.rrd"
    with Recorder(path) as rec:
        for st in steps:
            rec.stream.set_time("sim_time", duration=st.time_s)
            log_decision(rec.stream, st, boxes_for(st))
    back = read_recording(path).decision_steps()
    assert [b.labels for b in back] == [s.labels for s in steps]
    for b, s in zip(back, steps, strict=True):
        np.testing.assert_allclose(b.s, s.s)
        assert (b.chosen, b.target) == (s.chosen, s.target)

    chunks: dict[str, list[pa.RecordBatch]] = {}
    for c in RrdReader(str(path)).stream():
        chunks.setdefault(c.entity_path, []).append(c.to_record_batch())

    def rows(entity: str, column: str) -> dict[float, list]:
        out = {}
        for rb in chunks[entity]:
            times = rb.column("sim_time").cast(pa.int64()).to_pylist()
            for t, v in zip(times, rb.column(column).to_pylist(), strict=True):
                out[round(t * 1e-9, 6)] = v
        return out

    for key, sub in CHART_PATHS.items():
        chosen = rows(f"/decision/charts/{sub}/chosen", "BarChart:values")
        objects = rows(f"/decision/charts/{sub}/objects", "BarChart:values")
        for st in steps:
            assert st.time_s in chosen and st.time_s in objects, (sub, st.step)  # every step has its chart
            assert chosen[st.time_s][0]["buffer"] == pytest.approx([st.values(key)[st.chosen]])
            n_marked = 1 + (st.target is not None and st.target != st.chosen)
            assert len(objects[st.time_s][0]["buffer"]) == len(st.labels) - n_marked
    colours = rows("/decision/boxes/score_S", "Boxes3D:colors")
    for st in steps:
        c = np.array(colours[st.time_s], dtype=np.int64)
        rgb = np.stack([(c >> 24) & 255, (c >> 16) & 255, (c >> 8) & 255], axis=1)
        np.testing.assert_array_equal(rgb, ramp(st.s))
        assert tuple(rgb[np.argmax(st.s)]) == (253, 231, 37) and tuple(rgb[np.argmin(st.s)]) == (68, 1, 84)
    legend = rows("/decision/legend", "TextDocument:text")
    assert "chose **box_02**" in legend[1.5][0] and "target **not among the objects**" in legend[2.5][0]
    assert CELL.contains(spatial_positions(path)).all()


def test_decision_step_from_an_episode_record():
    record = {"slot": 4, "object": "box_09", "target_slot": 1,
              "decision": {"q": [0.2, -0.1, None, 0.5, 0.9], "influence": [0.01, -0.3, None, 0.0, 0.02],
                           "score": [0.5, 1.0, None, 0.2, 1.5], "choice": 4}}
    st = DecisionStep.from_record(0, record)
    assert st.slots == (0, 1, 3, 4) and st.labels == ("slot 0", "slot 1", "slot 3", "box_09")
    assert (st.chosen, st.target) == (3, 1)
    np.testing.assert_allclose(st.values("g"), [0.01, 0.3, 0.0, 0.02])
    assert DecisionStep.from_json(st.to_json()).to_json() == st.to_json()
    with pytest.raises(UsageError, match="no planner scores"):
        DecisionStep.from_record(0, {"slot": 0, "decision": {}})
    with pytest.raises(UsageError, match="chosen slot 2 has no scores"):
        DecisionStep.from_record(0, {**record, "decision": {**record["decision"], "choice": 2}})


def episode_json(path: Path, n_steps: int) -> Path:
    steps = []
    for k in range(n_steps):
        st = decision(k, n=6 - k, chosen=k % 2, target=3 - k)
        clean = {"q": st.q.round(5).tolist(), "influence": st.g.round(5).tolist(), "score": st.s.round(5).tolist(),
                 "choice": st.chosen, "names": list(st.labels)}
        steps.append({"slot": st.chosen, "object": st.labels[st.chosen], "target_slot": st.target,
                      "outcome": {"outcome": "removed"}, "feasible": 3, "decision": clean})
    path.write_text(json.dumps({"scenario": "pyramid", "seed": 3, "steps": steps}))
    return path


def test_figures_command_writes_one_column_per_step_from_json_and_rrd(tmp_path: Path, capsys):
    src = episode_json(tmp_path / "ep.json", 3)
    assert main(["figures", str(src), "--out", str(tmp_path / "a"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["steps"] == 3 and sorted(Path(p).name for p in out["figures"].values()) == [
        "fig7_influence_G.png", "fig8_removability_Q.png", "fig9_score_S.png"]
    assert main(["figures", str(src), "--out", str(tmp_path / "b")]) == 0
    for name in ("fig7_influence_G.png", "fig8_removability_Q.png", "fig9_score_S.png"):
        a, b = (tmp_path / d / name for d in ("a", "b"))
        assert a.read_bytes() == b.read_bytes()  # same data, same bytes
    assert not [p for p in (tmp_path / "a").iterdir() if p.suffix != ".png"]  # no temp files left
    one = episode_json(tmp_path / "one.json", 1)
    assert main(["figures", str(one), "--out", str(tmp_path / "c")]) == 0
    w3 = mpimg.imread(tmp_path / "a" / "fig9_score_S.png").shape[1]
    w1 = mpimg.imread(tmp_path / "c" / "fig9_score_S.png").shape[1]
    assert w3 > 2 * w1 * 0.9  # one column per step

    rrd = tmp_path / "ep.rrd"  # the same steps through a recording give the same figures
    data = json.loads(src.read_text())
    with Recorder(rrd) as rec:
        for k, r in enumerate(data["steps"]):
            st = DecisionStep.from_record(k, r, time_s=float(k))
            rec.stream.set_time("sim_time", duration=st.time_s)
            log_decision(rec.stream, st)
    assert main(["figures", str(rrd), "--out", str(tmp_path / "d")]) == 0
    assert [s.labels for s in read_recording(rrd).decision_steps()] == [
        DecisionStep.from_record(k, r).labels for k, r in enumerate(data["steps"])]


@pytest.mark.parametrize("make, message", [
    (lambda d: d / "missing.json", "no file"),
    (lambda d: (d / "ep.txt").write_text("{}") and d / "ep.txt", "must end in .rrd or .json"),
    (lambda d: (d / "bad.json").write_text("{nope") and d / "bad.json", "bad.json: not JSON"),
    (lambda d: (d / "nosteps.json").write_text('{"steps": []}') and d / "nosteps.json", "has no 'steps' list"),
    (lambda d: (d / "del.json").write_text('{"steps": [{"slot": 0, "decision": {}}]}') and d / "del.json",
     "no planner scores"),
])
def test_figures_bad_input_exits_2_with_one_line(tmp_path: Path, capsys, make, message):
    src = make(tmp_path)
    assert main(["figures", str(src), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_figures_refuses_a_recording_without_decisions_and_a_file_as_out(tmp_path: Path, capsys):
    rrd = tmp_path / "scene.rrd"
    with Recorder(rrd) as rec:
        rec.stream.log("twin/p", rr.Points3D([[0.4, 0.0, -0.3]]))
    assert main(["figures", str(rrd), "--out", str(tmp_path / "o")]) == 2
    assert "holds no decision records" in capsys.readouterr().err
    (tmp_path / "file").write_text("x")
    src = episode_json(tmp_path / "ep.json", 1)
    assert main(["figures", str(src), "--out", str(tmp_path / "file")]) == 2
    assert "is a file, expected a folder" in capsys.readouterr().err  # checked before reading (twin.io)


def test_scene_command_recording_is_framed_and_stays_in_the_cell(tmp_path: Path):
    rrd = tmp_path / "scene.rrd"
    assert main(["scene", "--scenario", "pyramid", "--seed", "0", "--rrd", str(rrd)]) == 0
    assert any(v.kind == "3D" and v.position is not None for v in read_blueprint(rrd))
    pos = spatial_positions(rrd)
    assert len(pos) > 30 and CELL.contains(pos).all()


def test_demo_recording_is_framed_in_the_cell_with_charts_at_every_step(tmp_path: Path, capsys):
    rrd = tmp_path / "demo.rrd"
    assert main(["demo", "--max-steps", "2", "--rrd", str(rrd), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    views = read_blueprint(rrd)
    assert {v.origin for v in views if v.kind == "BarChart"} == {f"/decision/charts/{p}" for p in CHART_PATHS.values()}
    assert [v.position for v in views if v.kind == "3D"] == [pytest.approx(EYE_POSITION, abs=1e-6)]
    pos = spatial_positions(rrd)
    assert CELL.contains(pos).all(), pos[~CELL.contains(pos)][:5]
    contents = read_recording(rrd)
    steps = contents.decision_steps()
    assert len(steps) == len(res["steps"]) == res["attempts"]  # every step has its decision view
    for k, (st, rec) in enumerate(zip(steps, res["steps"], strict=True)):
        from_json = DecisionStep.from_record(k, rec)  # the figures' source gives the same numbers
        assert st.labels == from_json.labels and st.chosen == from_json.chosen
        np.testing.assert_allclose(st.s, from_json.s, atol=1e-5)
        assert st.slots[st.chosen] == rec["slot"]  # labels are detections (det_NN), "object" the true name
    removed = [s["object"] for s in res["steps"] if s["outcome"]["success"]]
    cleared = [e for e in contents.entities if "Clear:is_recursive" in contents.components(e)]
    assert len(cleared) >= len(removed)  # removed objects were cleared, not parked away

"""Rerun logging: write real recordings with the rerun SDK and read them back from disk."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest
from rerun.chunk import RrdReader

from twin.errors import UsageError
from twin.geometry.box import Box
from twin.viz import (
    SIM_TIME,
    MujocoLogger,
    Recorder,
    log_bar_chart,
    log_boxes,
    log_depth,
    log_path,
    log_points,
    log_scalar,
    read_recording,
    side_by_side_blueprint,
)

# A small scene: floor, a resting two-box pile, a capsule arm link on a hinge under a
# dm_control-style prefixed parent, a mesh, a sphere that falls, hidden geoms that must not show.
MJCF = """
<mujoco>
  <option timestep="0.002"/>
  <asset>
    <material name="red" rgba="0.9 0.1 0.1 1"/>
    <mesh name="tetra" vertex="0 0 0  0.05 0 0  0 0.05 0  0 0 0.05"/>
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.1" rgba="0.8 0.8 0.8 1"/>
    <geom name="hidden_collision" type="box" size="0.1 0.1 0.1" pos="0 0 -1" group="3"/>
    <body name="pile/box_0" pos="0.5 0 0.02">
      <freejoint/>
      <geom name="pile/box_0" type="box" size="0.03 0.02 0.02" material="red"/>
    </body>
    <body name="pile/box_1" pos="0.5 0 0.06">
      <freejoint/>
      <geom name="pile/box_1" type="box" size="0.03 0.02 0.02" rgba="0.1 0.8 0.1 1"/>
      <geom name="invisible" type="sphere" size="0.01" rgba="1 1 1 0"/>
    </body>
    <body name="arm" pos="0 0 0.1">
      <geom name="base" type="cylinder" size="0.06 0.05"/>
      <body name="arm/link" pos="0 0 0.1">
        <joint name="hinge" type="hinge" axis="0 1 0"/>
        <geom name="arm/link_geom" type="capsule" size="0.04 0.15" pos="0 0 0.15"/>
      </body>
    </body>
    <body name="mesh_body" pos="-0.3 0 0.2">
      <geom type="mesh" mesh="tetra" rgba="0.2 0.2 0.9 1"/>
      <geom type="ellipsoid" size="0.02 0.03 0.04" pos="0 0.1 0"/>
    </body>
    <body name="faller" pos="0.2 0.3 0.5">
      <freejoint/>
      <geom name="ball" type="sphere" size="0.03"/>
    </body>
  </worldbody>
</mujoco>
"""


pytestmark = pytest.mark.usefixtures("strict_rerun")  # tests/conftest.py


@pytest.fixture
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(MJCF)


def run_and_record(model: mujoco.MjModel, path: Path, steps: int = 50) -> mujoco.MjData:
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with Recorder(path) as rec:
        logger = MujocoLogger(rec.stream, model)
        logger.log_state(data)
        for _ in range(steps):
            mujoco.mj_step(model, data)
            logger.log_state(data)
    return data


def test_recording_has_geometry_timeline_and_final_pose(model: mujoco.MjModel, tmp_path: Path):
    path = tmp_path / "episode.rrd"
    data = run_and_record(model, path)
    assert path.is_file() and not (tmp_path / "episode.rrd.tmp").exists()

    rec = read_recording(path)
    assert SIM_TIME in rec.timelines
    expected = {
        "/world/world/floor": "Mesh3D:vertex_positions",
        "/world/pile/box_0/pile_box_0": "Boxes3D:half_sizes",
        "/world/arm/link/arm_link_geom": "Capsules3D:lengths",
        "/world/arm/_body/base": "Cylinders3D:lengths",
        "/world/mesh_body/geom_7": "Mesh3D:triangle_indices",
        "/world/mesh_body/geom_8": "Ellipsoids3D:half_sizes",
        "/world/faller/ball": "Ellipsoids3D:half_sizes",
    }
    for entity, component in expected.items():
        assert component in rec.static_components[entity], entity
        assert "Transform3D:translation" in rec.static_components[entity], entity

    poses = rec.poses("/world/faller")
    assert poses.t.size == 51  # the initial state and every step: it never stops falling
    assert np.all(np.diff(poses.t) > 0)
    assert poses.t[-1] == pytest.approx(data.time, abs=1e-9)
    assert poses.t[-1] == pytest.approx(50 * model.opt.timestep, abs=1e-9)
    # The pose at data.time, i.e. of data.qpos, not the one-step-stale data.xpos of mj_step.
    now = mujoco.MjData(model)
    now.qpos[:] = data.qpos
    mujoco.mj_kinematics(model, now)
    ball = model.body("faller").id
    np.testing.assert_allclose(poses.translation[-1], now.xpos[ball], atol=1e-6)
    assert abs(now.xpos[ball, 2] - data.xpos[ball, 2]) > 1e-4
    q = now.xquat[ball]
    np.testing.assert_allclose(poses.quat_xyzw[-1], [*q[1:], q[0]], atol=1e-6)
    assert poses.translation[-1, 2] < 0.5 - 0.01  # it fell ~1.2 cm in 0.1 s

    # Welded bodies were logged once (first call) and never again.
    assert rec.poses("/world/mesh_body").t.size == 1
    assert rec.poses("/world/arm/_body").t.size == 1


def test_geometry_sizes_poses_and_colours_follow_the_model(model: mujoco.MjModel, tmp_path: Path):
    path = tmp_path / "geom.rrd"
    run_and_record(model, path, steps=1)
    chunks = {c.entity_path: c.to_record_batch() for c in RrdReader(str(path)).stream()}

    box = chunks["/world/pile/box_0/pile_box_0"]
    np.testing.assert_allclose(box.column("Boxes3D:half_sizes").to_pylist()[0][0], [0.03, 0.02, 0.02])
    # geom rgba is MuJoCo's default, so the material's red is used; 0.9 -> 230.
    assert box.column("Boxes3D:colors").to_pylist()[0][0] == 0xE61A1AFF

    cap = chunks["/world/arm/link/arm_link_geom"]
    assert cap.column("Capsules3D:lengths").to_pylist()[0][0] == pytest.approx(0.30)
    np.testing.assert_allclose(cap.column("Capsules3D:translations").to_pylist()[0][0], [0, 0, -0.15])
    # geom pose in its body frame
    np.testing.assert_allclose(cap.column("Transform3D:translation").to_pylist()[0][0], [0, 0, 0.15])

    mesh = chunks["/world/mesh_body/geom_7"]
    verts = np.array(mesh.column("Mesh3D:vertex_positions").to_pylist()[0])
    tris = np.array(mesh.column("Mesh3D:triangle_indices").to_pylist()[0])
    assert verts.shape == (model.mesh_vertnum[0], 3) and tris.shape == (4, 3)
    assert tris.max() == verts.shape[0] - 1


def test_hidden_geoms_are_not_drawn(model: mujoco.MjModel, tmp_path: Path):
    path = tmp_path / "hidden.rrd"
    run_and_record(model, path, steps=1)
    entities = read_recording(path).entities
    assert not any("hidden_collision" in e or "invisible" in e for e in entities)
    assert "/world/pile/box_1/pile_box_1" in entities


def test_failed_write_leaves_no_partial_file_and_keeps_the_old_one(tmp_path: Path):
    path = tmp_path / "run.rrd"
    with pytest.raises(RuntimeError, match="boom"), Recorder(path) as rec:
        log_scalar(rec.stream, "metrics/x", 1.0)
        rec.stream.flush()
        assert rec.tmp_path.is_file()  # data goes to the temp file while recording
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []

    path.write_bytes(b"previous recording")
    with pytest.raises(KeyboardInterrupt), Recorder(path) as rec:
        log_scalar(rec.stream, "metrics/x", 2.0)
        raise KeyboardInterrupt
    assert path.read_bytes() == b"previous recording"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.rrd"]


def test_settled_pile_is_not_relogged(model: mujoco.MjModel, tmp_path: Path):
    path = tmp_path / "pile.rrd"
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with Recorder(path) as rec:
        logger = MujocoLogger(rec.stream, model)
        n_bodies = len(logger.body_ids)
        assert logger.log_state(data) == n_bodies  # first call: everything
        assert logger.log_state(data) == 0  # nothing moved
        data.qpos[model.jnt_qposadr[model.joint("hinge").id]] = 0.3
        mujoco.mj_kinematics(model, data)
        assert logger.log_state(data) == 1  # only the arm link
        # Let the pile settle on the floor (0.6 s), then keep stepping.
        for _ in range(300):
            mujoco.mj_step(model, data)
            logger.log_state(data)
        t_settled = data.time
        counts = []
        for _ in range(25):
            mujoco.mj_step(model, data)
            counts.append(logger.log_state(data))
        assert max(counts) <= 1  # at most the ball, which may still roll
        assert logger.log_state(data, force=True) == n_bodies
    rec_back = read_recording(path)
    for box in ("/world/pile/box_0", "/world/pile/box_1"):
        t = rec_back.poses(box).t
        assert np.sum((t > t_settled + 1e-9) & (t < data.time - 1e-9)) == 0, box
        assert t[-1] == pytest.approx(data.time)  # the forced re-log


def test_two_roots_side_by_side_in_one_stream(model: mujoco.MjModel, tmp_path: Path):
    path = tmp_path / "bridge.rrd"
    real, twin = mujoco.MjData(model), mujoco.MjData(model)
    hinge = model.jnt_qposadr[model.joint("hinge").id]
    blueprint = side_by_side_blueprint(["real", "twin"], bar_charts=["scores"])
    with Recorder(path, blueprint=blueprint) as rec:
        loggers = {
            "real": MujocoLogger(rec.stream, model, "real"),
            "twin": MujocoLogger(rec.stream, model, root="/twin/"),
        }
        for k in range(10):
            real.qpos[hinge], twin.qpos[hinge] = 0.05 * k, 0.05 * k + 0.01
            real.time = twin.time = 0.1 * k
            for d in (real, twin):
                mujoco.mj_kinematics(model, d)
            loggers["real"].log_state(real)
            loggers["twin"].log_state(twin)
    rec_back = read_recording(path)
    assert "/real/arm/link/arm_link_geom" in rec_back.entities
    assert "/twin/arm/link/arm_link_geom" in rec_back.entities
    link = model.body("arm/link").id
    for root, d in (("real", real), ("twin", twin)):
        poses = rec_back.poses(f"/{root}/arm/link")
        assert poses.t.size == 10 and poses.t[-1] == pytest.approx(0.9)
        q = d.xquat[link]
        np.testing.assert_allclose(poses.quat_xyzw[-1], [*q[1:], q[0]], atol=1e-6)
    assert len(RrdReader(str(path)).blueprints()) == 1


def test_helpers_write_what_they_are_given(tmp_path: Path):
    path = tmp_path / "helpers.rrd"
    rng = np.random.default_rng(0)
    boxes = [
        Box("obj_0", np.array([0.5, 0.0, 0.02]), np.array([0.06, 0.04, 0.04])),
        Box(
            "obj_1",
            np.array([0.5, 0.1, 0.02]),
            np.array([0.05, 0.05, 0.04]),
            np.array([np.cos(0.2), 0.0, 0.0, np.sin(0.2)]),
        ),
    ]
    T_base_cam = np.eye(4)
    T_base_cam[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking straight down
    T_base_cam[:3, 3] = [0.5, 0.0, 1.0]
    # Duck-typed like twin.perception.camera.CameraModel.
    camera = SimpleNamespace(width=8, height=6, fx=10.0, fy=11.0, cx=3.5, cy=2.5, T_base_cam=T_base_cam)
    scores = np.array([0.1, 0.7, 0.3, 0.9])
    with Recorder(path) as rec:
        s = rec.stream
        s.set_time(SIM_TIME, duration=0.5)
        log_boxes(s, "world/estimated", boxes, (255, 0, 0))
        log_points(s, "world/cloud", rng.normal(size=(100, 3)), labels=rng.integers(-1, 3, 100))
        log_path(s, "world/plan", [[0.0, 0.0, 0.0], [0.1, 0.0, 0.2], [0.5, 0.0, 0.1]])
        log_path(s, "world/plans", [np.zeros((2, 3)), np.ones((3, 3))])
        log_scalar(s, "metrics/disturbance_m", 0.012)
        log_bar_chart(s, "scores", scores, highlight_index=2)
        log_depth(s, "world/camera", np.full((6, 8), 0.7), camera)

    rec_back = read_recording(path)
    chunks = {c.entity_path: c.to_record_batch() for c in RrdReader(str(path)).stream()}
    est = chunks["/world/estimated"]
    np.testing.assert_allclose(
        est.column("Boxes3D:half_sizes").to_pylist()[0], [[0.03, 0.02, 0.02], [0.025, 0.025, 0.02]]
    )
    assert est.column("Boxes3D:labels").to_pylist()[0] == ["obj_0", "obj_1"]
    assert len(chunks["/world/cloud"].column("Points3D:positions").to_pylist()[0]) == 100
    assert len(chunks["/world/plans"].column("LineStrips3D:strips").to_pylist()[0]) == 2
    assert chunks["/metrics/disturbance_m"].column("Scalars:scalars").to_pylist()[0] == [0.012]
    target = chunks["/scores/target"]
    assert target.column("BarChart:abscissa").to_pylist()[0] is not None
    others = rec_back.components("/scores/objects")
    assert "BarChart:values" in others and "BarChart:values" in rec_back.components("/scores/target")
    cam = chunks["/world/camera"]
    np.testing.assert_allclose(cam.column("Transform3D:translation").to_pylist()[0][0], [0.5, 0.0, 1.0])
    pinhole = chunks["/world/camera/image"]
    K = np.array(pinhole.column("Pinhole:image_from_camera").to_pylist()[0][0]).reshape(3, 3).T  # column-major
    np.testing.assert_allclose(K, [[10.0, 0.0, 3.5], [0.0, 11.0, 2.5], [0.0, 0.0, 1.0]])
    assert pinhole.column("Pinhole:resolution").to_pylist()[0][0] == [8.0, 6.0]
    depth = chunks["/world/camera/image/depth"]
    fmt = depth.column("DepthImage:format").to_pylist()[0][0]
    assert (fmt["width"], fmt["height"]) == (8, 6)
    assert depth.column("DepthImage:meter").to_pylist()[0] == [1.0]
    assert "DepthImage:buffer" in rec_back.components("/world/camera/image/depth")
    assert SIM_TIME in rec_back.timelines


def test_bar_chart_splits_target_from_the_rest(tmp_path: Path):
    path = tmp_path / "bars.rrd"
    with Recorder(path) as rec:
        log_bar_chart(rec.stream, "q", [0.1, 0.7, 0.3, 0.9], highlight_index=1)
    chunks = {c.entity_path: c.to_record_batch() for c in RrdReader(str(path)).stream()}

    def bars(entity: str) -> tuple[list[float], list[float]]:
        rb = chunks[entity]
        values = rb.column("BarChart:values").to_pylist()[0][0]["buffer"]
        abscissa = rb.column("BarChart:abscissa").to_pylist()[0][0]["buffer"]
        return values, abscissa

    assert bars("/q/target") == (pytest.approx([0.7]), [1.0])
    assert bars("/q/objects") == (pytest.approx([0.1, 0.3, 0.9]), [0.0, 2.0, 3.0])
    colors = {e: chunks[e].column("BarChart:color").to_pylist()[0][0] for e in ("/q/target", "/q/objects")}
    assert colors["/q/target"] != colors["/q/objects"]


def test_bad_input_raises_usage_error(model: mujoco.MjModel, tmp_path: Path):
    with pytest.raises(UsageError, match=r"\.rrd"):
        Recorder(tmp_path / "run.txt")
    with pytest.raises(UsageError, match="not open"):
        Recorder(tmp_path / "run.rrd").stream  # noqa: B018
    with Recorder(tmp_path / "run.rrd") as rec:
        s = rec.stream
        with pytest.raises(UsageError, match="root"):
            MujocoLogger(s, model, root="//")
        with pytest.raises(UsageError, match=r"\(N, 3\)"):
            log_points(s, "p", np.zeros((4, 2)))
        with pytest.raises(UsageError, match=r"0\.\.3"):
            log_bar_chart(s, "b", [1.0, 2.0, 3.0, 4.0], highlight_index=4)
        with pytest.raises(UsageError, match="T_base_cam"):
            log_depth(s, "c", np.zeros((2, 2)), SimpleNamespace(width=2, height=2))
        with pytest.raises(UsageError, match=r"\(6, 8\)"):
            cam = SimpleNamespace(width=8, height=6, fx=1, fy=1, cx=1, cy=1, T_base_cam=np.eye(4))
            log_depth(s, "c", np.zeros((8, 6)), cam)
        with pytest.raises(UsageError, match="2 points"):
            log_path(s, "path", [[0.0, 0.0, 0.0]])
        with pytest.raises(UsageError, match=r"0\.\.1"):
            log_boxes(s, "b", [], (2.0, 0.0, 0.0))
        with pytest.raises(UsageError, match="distinct"):
            side_by_side_blueprint(["twin", "/twin"])

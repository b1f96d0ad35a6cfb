"""Camera side of the bridge: calibration files (validated on load) and the librealsense frame
path, exercised with pyrealsense2's software_device fed depth rendered by the twin."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest
from requires import require

from hardware.drivers.calibration import FORMAT, load_calibration, save_calibration, validate_transform
from twin.errors import DataError, UsageError

rs = require("pyrealsense2")


def _rigid(yaw: float = 0.3, t=(0.5, -0.1, 1.2)) -> np.ndarray:
    T = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]] @ np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = t
    return T


def test_calibration_round_trip(tmp_path):
    path = save_calibration(tmp_path / "cal.json", _rigid(), camera_serial="123", note="test")
    assert json.loads(path.read_text())["format"] == FORMAT
    np.testing.assert_allclose(load_calibration(path), _rigid())


@pytest.mark.parametrize(("change", "message"), [
    (lambda T: T * np.array([[1.01], [1], [1], [1]]), "not orthonormal"),
    (lambda T: T @ np.diag([1.0, 1.0, -1.0, 1.0]), "det -1"),
    (lambda T: np.vstack([T[:3], [[0, 0, 0.1, 1]]]), "last row must be 0 0 0 1"),
    (lambda T: np.where(np.eye(4, dtype=bool), np.nan, T), "field 'T_base_cam' item 0: item 0: must be a finite"),
    (lambda T: T[:3], "field 'T_base_cam' must hold 4 items, got 3"),
    (lambda T: T + np.pad(np.array([[0, 0, 0, 9.0]]), ((0, 3), (0, 0))), "not a work cell"),
])
def test_bad_transforms_are_refused_with_the_reason(tmp_path, change, message):
    T = change(_rigid())
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"format": FORMAT, "T_base_cam": np.asarray(T).tolist()}))
    with pytest.raises(DataError, match=message):  # the file's contents: a data error, not a bad argument
        load_calibration(path)


def test_bad_files_are_refused(tmp_path):
    with pytest.raises(UsageError, match="not found"):
        load_calibration(tmp_path / "missing.json")
    (tmp_path / "a.json").write_text("{not json")
    with pytest.raises(DataError, match=r"a\.json: not JSON"):
        load_calibration(tmp_path / "a.json")
    (tmp_path / "b.json").write_text(json.dumps({"T_base_cam": _rigid().tolist()}))
    with pytest.raises(DataError, match="field 'format' of the camera calibration is missing"):
        load_calibration(tmp_path / "b.json")
    (tmp_path / "c.json").write_text(json.dumps({"format": FORMAT, "T_base_cam": _rigid().tolist(), "colour": 1}))
    with pytest.raises(DataError, match="unknown field 'colour'"):
        load_calibration(tmp_path / "c.json")
    (tmp_path / "d.json").write_text(json.dumps({"format": "clutternav-camera-calibration/9", "T_base_cam": []}))
    with pytest.raises(DataError, match="field 'format' is 'clutternav-camera-calibration/9'"):
        load_calibration(tmp_path / "d.json")
    with pytest.raises(DataError, match="4x4 array of numbers"):
        validate_transform([["a"] * 4] * 4)


def test_software_device_carries_twin_depth_and_intrinsics(scenario_factory):
    from hardware.drivers.realsense import SoftwareRealSense
    from twin.perception import PerceptionParams, deproject, perceive
    from twin.perception.camera import CameraModel, render

    sc = scenario_factory("stack", 0)
    scene = sc.scene
    cam = CameraModel.from_mujoco(scene.model, scene.data, "overhead")
    with mujoco.Renderer(scene.model, cam.height, cam.width) as renderer:
        depth = render(renderer, scene.data, cam).depth
    device = SoftwareRealSense(cam)
    try:
        device.inject(depth)
        got, got_cam = device.read()
    finally:
        device.close()
    assert (got_cam.width, got_cam.height) == (cam.width, cam.height)
    np.testing.assert_allclose([got_cam.fx, got_cam.fy, got_cam.cx, got_cam.cy], [cam.fx, cam.fy, cam.cx, cam.cy],
                               rtol=1e-6)  # librealsense stores intrinsics as float32
    valid = np.isfinite(depth)
    assert np.array_equal(np.isfinite(got), valid)
    assert np.max(np.abs(got[valid] - depth[valid])) <= 0.0005 + 1e-6  # z16 at 1 mm units
    # the frame deprojects to the same base-frame points (within the quantisation) ...
    a, b = deproject(depth, cam, 8), deproject(got, got_cam, 8)
    ok = np.all(np.isfinite(a), axis=-1)
    assert np.max(np.linalg.norm(a[ok] - b[ok], axis=-1)) < 0.002
    # ... and perception sees in it what it sees in the same depth quantised to z16 counts: the
    # frame path adds nothing but the device's 1 mm quantisation
    quantised = (np.round(depth.astype(np.float64) / 0.001) * 0.001).astype(np.float32)
    params = PerceptionParams(stride=2)
    pa, pb = perceive(quantised, cam, params).boxes, perceive(got, got_cam, params).boxes
    assert len(pa) == len(pb) >= 1
    np.testing.assert_allclose([x.pos for x in pa], [x.pos for x in pb], atol=1e-4)


def test_software_device_rejects_wrong_image_size():
    from hardware.drivers.realsense import SoftwareRealSense
    from twin.perception.camera import CameraModel

    dev = SoftwareRealSense(CameraModel(32, 24, 30.0, 30.0, 15.5, 11.5))
    try:
        with pytest.raises(UsageError, match="24x32"):
            dev.inject(np.ones((10, 10)))
    finally:
        dev.close()


def test_a_real_cell_world_finds_the_target_by_colour_in_the_camera_frames(scenario_factory):
    """The real-cell path end to end, the twin as the camera: depth and colour rendered by the
    twin go through librealsense frames (software_device), `CameraWorld` reads both, and the
    observation's target slot is the black cuboid — found in the colour frame, not from truth
    (the truth only checks it). Without a colour stream there is no target slot."""
    from hardware.drivers.realsense import SoftwareRealSense
    from hardware.episode.world import CameraWorld
    from twin.perception.camera import CameraModel, render

    sc = scenario_factory("hw_surface", 0)
    scene = sc.scene
    cam = CameraModel.from_mujoco(scene.model, scene.data, "overhead")
    with mujoco.Renderer(scene.model, cam.height, cam.width) as renderer:
        frame = render(renderer, scene.data, cam, rgb=True)
    device = SoftwareRealSense(cam)
    try:
        device.inject(frame.depth, frame.rgb)
        world = CameraWorld(depth=device.read, calibration=cam.T_base_cam, colour=device.colour, settle_wait_s=0.0)
        obs = world.observe()
        cloud = obs.extras["cloud"]
        assert obs.target_slot is not None
        box = obs.boxes[obs.target_slot]
        assert box is not None and np.linalg.norm(box.pos[:2] - scene.pos(sc.target)[:2]) < 0.02
        assert cloud is not None and len(cloud) > 0
        # what `run --dataset` keeps per frame on a real cell: the images this observation used
        depth, rgb = world.camera_images()
        assert rgb is not None and np.array_equal(rgb, frame.rgb)
        ok = np.isfinite(frame.depth)
        assert np.array_equal(np.isfinite(depth), ok) and np.abs(depth[ok] - frame.depth[ok]).max() <= 0.0005  # z16 mm
        from hardware.episode.dataset_capture import CellFrames, depth_mm, resize_nearest

        frames = CellFrames(np.zeros, np.zeros, lambda: None, world.camera_images)  # type: ignore[arg-type]
        frames.observed()
        held_depth, held_rgb = frames._held
        assert held_depth.shape == (48, 64) and np.array_equal(held_depth, depth_mm(resize_nearest(depth)))
        assert np.array_equal(held_rgb, resize_nearest(frame.rgb)) and held_rgb.max() > 0
        device.inject(frame.depth)  # depth only
        obs = CameraWorld(depth=device.read, calibration=cam.T_base_cam, settle_wait_s=0.0).observe()
        assert obs.target_slot is None
    finally:
        device.close()

"""The overhead camera model: intrinsics, pose convention, rendered depth/segmentation, noise."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import pytest

from twin.errors import UsageError
from twin.perception.camera import CameraModel, DepthNoise, apply_depth_noise, render
from twin.perception.deproject import deproject

# A minimal scene of our own (table plane z = 0, two boxes, the project's camera), so the camera
# code is tested independently of how the twin composes its scene.
XML = """
<mujoco>
  <visual><global offwidth="640" offheight="480"/></visual>
  <worldbody>
    <geom name="table" type="box" size="0.4 0.5 0.01" pos="0.5 0 -0.01"/>
    <camera name="overhead" pos="0.5 0 1.0" xyaxes="0 -1 0 1 0 0" fovy="58"
            resolution="640 480"/>
    <body name="box_00" pos="0.65 0 0.04"><freejoint/>
      <geom type="box" size="0.04 0.04 0.04"/></body>
    <body name="box_01" pos="0.5 0.2 0.035"><freejoint/>
      <geom type="box" size="0.035 0.045 0.035"/></body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def sim() -> tuple[mujoco.MjModel, mujoco.MjData, mujoco.Renderer]:
    model = mujoco.MjModel.from_xml_string(XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    renderer = mujoco.Renderer(model, 480, 640)
    yield model, data, renderer
    renderer.close()


def test_intrinsics_and_pose_follow_opencv(sim):
    model, data, _ = sim
    cam = CameraModel.from_mujoco(model, data, "overhead")
    assert (cam.width, cam.height) == (640, 480)
    assert cam.fy == pytest.approx(240.0 / np.tan(np.deg2rad(29.0)))
    assert cam.fx == cam.fy and (cam.cx, cam.cy) == (319.5, 239.5)
    # Optical axis (OpenCV +z) looks down; image right (+x) is base -y; image down (+y) is -x.
    R = cam.T_base_cam[:3, :3]
    np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(R[:, 0], [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(R[:, 1], [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(cam.T_base_cam[:3, 3], [0.5, 0, 1.0])


def test_rendered_depth_lands_on_the_geometry(sim):
    _, data, renderer = sim
    frame = render(renderer, data, segmentation=True)
    assert frame.depth.shape == (480, 640) and frame.depth.dtype == np.float32
    assert frame.depth[240, 320] == pytest.approx(1.0, abs=1e-4)  # table under the camera
    points = deproject(frame.depth, frame.camera)
    seg = frame.segmentation
    assert seg is not None
    names = np.array(frame.body_names)
    table = seg == 0  # the world body
    np.testing.assert_allclose(points[table][:, 2], 0.0, atol=2e-4)
    for name, top in (("box_00", 0.08), ("box_01", 0.07)):
        mask = seg == list(names).index(name)
        z = points[mask][:, 2]
        assert np.mean(np.abs(z - top) < 1e-3) > 0.8  # mostly the top face
    # box_00 sits at +x of the camera: upper half of the image; box_01 at +y: left half.
    v0, u0 = np.nonzero(seg == list(names).index("box_00"))
    v1, u1 = np.nonzero(seg == list(names).index("box_01"))
    assert v0.mean() < 239.5 - 50 and abs(u0.mean() - 319.5) < 5
    assert u1.mean() < 319.5 - 50 and abs(v1.mean() - 239.5) < 5
    # Deprojected box pixels are inside the true box footprint.
    p0 = points[seg == list(names).index("box_00")]
    assert np.all(np.abs(p0[:, 0] - 0.65) <= 0.0405) and np.all(np.abs(p0[:, 1]) <= 0.0405)


def test_rgb_and_sky_are_reported(sim):
    model, _, renderer = sim
    data2 = mujoco.MjData(model)
    mujoco.mj_forward(model, data2)
    frame = render(renderer, data2, rgb=True, segmentation=True)
    assert frame.rgb is not None and frame.rgb.shape == (480, 640, 3)
    assert frame.rgb.dtype == np.uint8
    # The table is 0.8 m x 1 m, so the image corners see nothing: NaN depth, id -1.
    assert np.isnan(frame.depth[0, 0]) and frame.segmentation is not None
    assert frame.segmentation[0, 0] == -1


def test_noise_is_off_by_default_and_seeded(sim):
    _, data, renderer = sim
    clean = render(renderer, data).depth
    clean2 = render(renderer, data).depth
    np.testing.assert_array_equal(np.nan_to_num(clean), np.nan_to_num(clean2))
    a = render(renderer, data, noise=DepthNoise(), rng=np.random.default_rng(3)).depth
    b = render(renderer, data, noise=DepthNoise(), rng=np.random.default_rng(3)).depth
    c = render(renderer, data, noise=DepthNoise(), rng=np.random.default_rng(4)).depth
    np.testing.assert_array_equal(np.nan_to_num(a), np.nan_to_num(b))
    assert not np.array_equal(np.nan_to_num(a), np.nan_to_num(c))


def test_noise_grows_with_depth_squared_and_drops_edges(sim):
    _, data, renderer = sim
    frame = render(renderer, data)
    noise = DepthNoise(depth_unit_m=0.0, random_dropout=0.0)
    flat = np.full((480, 640), 1.0, dtype=np.float32)
    far = np.full((480, 640), 2.0, dtype=np.float32)
    s1 = np.nanstd(apply_depth_noise(flat, frame.camera, noise, np.random.default_rng(0)))
    s2 = np.nanstd(apply_depth_noise(far, frame.camera, noise, np.random.default_rng(0)))
    expected = noise.subpixel / (frame.camera.fx * noise.baseline_m)
    assert s1 == pytest.approx(expected, rel=0.05)
    assert s2 / s1 == pytest.approx(4.0, rel=0.05)
    noisy = apply_depth_noise(frame.depth, frame.camera, noise, np.random.default_rng(0))
    dropped = np.isnan(noisy) & np.isfinite(frame.depth)
    assert dropped.sum() > 100  # at the box outlines
    # Away from outlines (the table centre strip) nothing is dropped.
    assert not dropped[300:380, 300:340].any()


def test_bad_input_raises_usage_error(sim):
    model, data, renderer = sim
    with pytest.raises(UsageError, match="no camera named"):
        CameraModel.from_mujoco(model, data, "wrist")
    small = mujoco.Renderer(model, 240, 320)
    with pytest.raises(UsageError, match="renderer is 320x240"):
        render(small, data)
    small.close()
    with pytest.raises(UsageError, match="Generator"):
        render(renderer, data, noise=DepthNoise())
    with pytest.raises(UsageError, match="4x4"):
        CameraModel(640, 480, 400.0, 400.0, 319.5, 239.5, np.eye(3))

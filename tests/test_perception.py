"""Perception: deprojection, table removal, segmentation into boxes, scored against the truth."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import pytest

from twin.errors import UsageError
from twin.perception import PerceptionParams, deproject, perceive, project
from twin.perception.boxes import BoxFitParams
from twin.perception.camera import CameraModel, DepthNoise, Frame, render
from twin.perception.deproject import fit_table_plane
from twin.perception.evaluate import Evaluation, evaluate, visibility
from twin.perception.footprint import Rect, grow_hidden
from twin.sim.compose import ObjectSpec
from twin.sim.physics import TABLE_TOP_Z
from twin.sim.scene import Scene

T = TABLE_TOP_Z


def yaw(a: float) -> tuple[float, float, float, float]:
    return (float(np.cos(a / 2)), 0.0, 0.0, float(np.sin(a / 2)))


def spec(i: int, size: tuple[float, float, float], x: float, y: float, z_bottom: float,
         a: float = 0.0) -> ObjectSpec:
    return ObjectSpec(f"box_{i:02d}", size, (x, y, T + z_bottom + size[2] / 2), yaw(a))


# Static scenes placed exactly (no physics needed): the twin's work cell with a few cuboids.
SCENES: dict[str, list[ObjectSpec]] = {
    "separate": [spec(0, (0.08, 0.08, 0.08), 0.50, 0.00, 0.0, 0.3),
                 spec(1, (0.07, 0.09, 0.075), 0.62, 0.12, 0.0, -0.6),
                 spec(2, (0.09, 0.075, 0.085), 0.38, -0.15, 0.0, 0.1),
                 spec(3, (0.085, 0.08, 0.07), 0.40, 0.15, 0.0, 1.0)],
    "stack_of_two": [spec(0, (0.09, 0.085, 0.08), 0.50, 0.0, 0.0, 0.2),
                     spec(1, (0.08, 0.075, 0.07), 0.505, 0.005, 0.0805, 0.5)],
    "partly_under": [spec(0, (0.085, 0.085, 0.08), 0.50, 0.0, 0.0, 0.0),
                     spec(1, (0.08, 0.08, 0.075), 0.53, 0.035, 0.0805, 0.15),
                     spec(2, (0.075, 0.09, 0.08), 0.62, -0.10, 0.0, 0.7)],
}


def frame_of(scene: Scene, **kw) -> Frame:
    renderer = mujoco.Renderer(scene.model, 480, 640)
    try:
        return render(renderer, scene.data, segmentation=True, **kw)
    finally:
        renderer.close()


def score(scene: Scene, frame: Frame, params: PerceptionParams | None = None) -> Evaluation:
    result = perceive(frame.depth, frame.camera, params)
    truth = scene.true_boxes()
    assert frame.segmentation is not None
    vis = visibility(truth, frame.segmentation, frame.body_names, frame.depth, frame.camera)
    return evaluate(result.boxes, truth, vis)


def test_deproject_project_round_trip():
    rng = np.random.default_rng(0)
    R, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    T_base_cam = np.eye(4)
    T_base_cam[:3, :3] = R * np.sign(np.linalg.det(R))
    T_base_cam[:3, 3] = [0.4, -0.1, 0.9]
    cam = CameraModel(64, 48, 50.0, 52.0, 31.0, 24.5, T_base_cam)
    depth = rng.uniform(0.3, 2.0, size=(48, 64)).astype(np.float32)
    depth[5, 7] = np.nan
    points = deproject(depth, cam)
    assert np.isnan(points[5, 7]).all()
    ok = np.isfinite(points[..., 0])
    uv, z = project(points[ok], cam)
    vv, uu = np.nonzero(ok)
    np.testing.assert_allclose(uv[:, 0], uu, atol=1e-9)
    np.testing.assert_allclose(uv[:, 1], vv, atol=1e-9)
    np.testing.assert_allclose(z, depth[ok], rtol=1e-6)
    # Every camera-frame ray has length z / cos(angle to the optical axis) from the centre.
    p_cam = (points[ok] - T_base_cam[:3, 3]) @ T_base_cam[:3, :3]
    np.testing.assert_allclose(p_cam[:, 2], depth[ok], rtol=1e-6)
    with pytest.raises(UsageError, match="shape"):
        deproject(depth[:10], cam)


@pytest.fixture(scope="module")
def scenes() -> dict[str, tuple[Scene, Frame]]:
    out = {}
    for name, objects in SCENES.items():
        scene = Scene.build(objects, with_robot=False)
        out[name] = (scene, frame_of(scene))
    return out


def test_table_plane_removed(scenes):
    _, frame = scenes["separate"]
    result = perceive(frame.depth, frame.camera)
    on_object = result.object_labels >= 0
    assert on_object.sum() > 500  # 4 box tops at stride 2
    z = result.points[on_object][:, 2]
    assert np.all(z > T + 0.005)
    # A bare table gives no detections.
    empty = Scene.build([], with_robot=False)
    bare = frame_of(empty)
    assert perceive(bare.depth, bare.camera).boxes == []


def test_ransac_recovers_an_offset_table(scenes):
    _, frame = scenes["separate"]
    points = deproject(frame.depth, frame.camera)
    plane = fit_table_plane(points, T + 0.012, band=0.03, rng=np.random.default_rng(0))
    np.testing.assert_allclose(plane[:3], [0, 0, 1], atol=1e-3)
    assert -plane[3] == pytest.approx(T, abs=1e-3)
    # With the table height off by 12 mm, "ransac" still finds the four boxes, "known" fails.
    off = PerceptionParams(table_z=T + 0.012, table="ransac")
    assert len(perceive(frame.depth, frame.camera, off).boxes) == 4


@pytest.mark.parametrize("name", list(SCENES))
def test_static_scenes_meet_targets(scenes, name):
    scene, frame = scenes[name]
    ev = score(scene, frame)
    assert ev.n_eligible >= (1 if name == "stack_of_two" else 2)
    assert ev.recall >= 0.9, ev.matches
    assert ev.precision >= 0.9, ev.matches
    assert ev.centroid_error_median_m < 0.01
    assert ev.size_error_median_m < 0.01


def test_detections_are_named_and_ordered(scenes):
    _, frame = scenes["separate"]
    result = perceive(frame.depth, frame.camera)
    assert [b.name for b in result.boxes] == [f"det_{k:02d}" for k in range(len(result.boxes))]
    xs = [b.pos[0] for b in result.boxes]
    assert xs == sorted(xs)
    again = perceive(frame.depth.copy(), frame.camera)
    for a, b in zip(result.boxes, again.boxes, strict=True):
        np.testing.assert_array_equal(a.pos, b.pos)
        np.testing.assert_array_equal(a.quat, b.quat)
    # The AABBs hold the oriented boxes: yaw 0 and at least as large along x and y.
    for box, aabb in zip(result.boxes, result.aabbs, strict=True):
        assert aabb.yaw == 0.0
        assert np.all(aabb.size[:2] >= box.size[:2] - 1e-9)


@pytest.fixture(scope="module")
def settled(scenario_factory):
    """``get(name, seed) -> (scene, frame)``: the session's cached settled scenarios (read only),
    rendered once per module."""
    frames: dict[tuple[str, int], tuple[Scene, Frame]] = {}

    def get(name: str, seed: int) -> tuple[Scene, Frame]:
        if (name, seed) not in frames:
            scene = scenario_factory(name, seed).scene
            frames[(name, seed)] = (scene, frame_of(scene))
        return frames[(name, seed)]

    return get


# The targets, with noise off: recall >= 0.9 of the objects with >= 30 % of their top
# face visible, median centroid and size errors < 1 cm. Precision is not a target; it is
# checked loosely so that a flood of false boxes cannot pass.
@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("name", ["clutter", "pyramid", "stack", "wall"])
def test_settled_scenarios_meet_targets(settled, name, seed):
    scene, frame = settled(name, seed)
    ev = score(scene, frame)
    assert ev.n_eligible >= {"clutter": 15, "pyramid": 15, "stack": 1, "wall": 5}[name]
    assert ev.recall >= 0.9, ev.matches
    assert ev.precision >= 0.85, ev.matches
    assert ev.centroid_error_median_m < 0.01
    assert ev.size_error_median_m < 0.01


def test_clutter_meets_targets_without_the_size_prior(settled):
    """In the clutter the boxes stand on the table or on visible boxes: geometry alone does it."""
    scene, frame = settled("clutter", 0)
    ev = score(scene, frame, PerceptionParams(fit=BoxFitParams(extent_prior=None)))
    assert ev.recall >= 0.9
    assert ev.centroid_error_median_m < 0.01
    assert ev.size_error_median_m < 0.01


def test_hidden_part_of_a_top_face_is_restored(scenes):
    """box_00 lies partly under box_01: its visible top is cut short by the box above, and the
    fitted footprint must not stop at the occluder's edge."""
    scene, frame = scenes["partly_under"]
    result = perceive(frame.depth, frame.camera)
    truth = {b.name: b for b in scene.true_boxes()}
    lower = min(result.boxes, key=lambda b: np.linalg.norm(b.pos - truth["box_00"].pos))
    assert np.linalg.norm(lower.pos - truth["box_00"].pos) < 0.01
    assert np.max(np.abs(np.sort(lower.size) - np.sort(truth["box_00"].size))) < 0.01


def test_grow_hidden_extends_towards_the_open_edge():
    e1, e2, n = np.eye(3)
    open_hi = np.array([[False, True], [False, False]])
    rect = Rect(np.zeros(3), e1, e2, n, np.array([0.04, 0.08]), open_hi)
    grown = grow_hidden(rect, 0.07, 0.08)
    np.testing.assert_allclose(grown.extent, [0.08, 0.08])
    np.testing.assert_allclose(grown.centre, [0.02, 0.0, 0.0])  # the visible part stays put
    both = Rect(np.zeros(3), e1, e2, n, np.array([0.04, 0.05]), np.ones((2, 2), bool))
    np.testing.assert_allclose(grow_hidden(both, 0.07, 0.08).centre, 0.0)
    closed = Rect(np.zeros(3), e1, e2, n, np.array([0.04, 0.05]), np.zeros((2, 2), bool))
    np.testing.assert_allclose(grow_hidden(closed, 0.07, 0.08).extent, [0.04, 0.05])


def test_footprint_edges_are_sub_pixel(scenes):
    """Separate boxes on the table: every extent within 3 mm (a grid cell is ~5.6 mm)."""
    scene, frame = scenes["separate"]
    ev = score(scene, frame, PerceptionParams(fit=BoxFitParams(extent_prior=None)))
    assert len(ev.matches) == 4
    assert max(m[3] for m in ev.matches) < 0.003
    assert max(m[2] for m in ev.matches) < 0.003


def test_noise_on_clutter_is_reported(settled):
    """With RealSense-like noise the targets are reported, not required; a loose floor."""
    scene, clean = settled("clutter", 0)
    noisy = frame_of(scene, noise=DepthNoise(), rng=np.random.default_rng(0))
    result = perceive(noisy.depth, noisy.camera, PerceptionParams.for_noisy_depth())
    truth = scene.true_boxes()
    assert clean.segmentation is not None
    vis = visibility(truth, clean.segmentation, clean.body_names, clean.depth, clean.camera)
    ev = evaluate(result.boxes, truth, vis)
    assert ev.recall >= 0.8
    assert ev.centroid_error_median_m < 0.015


def test_noise_on_still_finds_objects(scenes):
    scene, clean = scenes["partly_under"]
    noisy = frame_of(scene, noise=DepthNoise(), rng=np.random.default_rng(0))
    result = perceive(noisy.depth, noisy.camera, PerceptionParams.for_noisy_depth())
    truth = scene.true_boxes()
    assert clean.segmentation is not None
    vis = visibility(truth, clean.segmentation, clean.body_names, clean.depth, clean.camera)
    ev = evaluate(result.boxes, truth, vis)
    assert ev.recall >= 0.9
    assert ev.centroid_error_median_m < 0.01


def test_degenerate_frames_give_empty_results():
    cam = CameraModel(64, 48, 50.0, 50.0, 31.5, 23.5)
    T_down = np.eye(4)
    T_down[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T_down[:3, 3] = [0.5, 0.0, 1.0]
    down = CameraModel(64, 48, 50.0, 50.0, 31.5, 23.5, T_down)
    up = CameraModel(64, 48, 50.0, 50.0, 31.5, 23.5, np.eye(4) @ np.diag([1, 1, 1, 1.0]))
    for camera, depth in ((down, np.full((48, 64), np.nan)), (down, np.zeros((48, 64))),
                          (down, np.full((48, 64), np.inf)), (up, np.ones((48, 64))),
                          (cam, np.ones((48, 64)))):
        result = perceive(depth, camera)
        assert result.boxes == [] and result.aabbs == []
        assert result.object_labels.shape == (24, 32)  # default stride 2
        assert (result.object_labels == -1).all()
    with pytest.raises(UsageError, match="table mode"):
        PerceptionParams(table="guess")
    with pytest.raises(UsageError, match="stride"):
        PerceptionParams(stride=0)


def test_batched_planes_equal_one_fit_per_surface():
    """`planes_of` (bincount moments, one batched eigh) gives each label the centroid and normal
    `plane_of` fits to that label's points alone; unlabelled points (-1) are ignored."""
    from twin.perception.footprint import plane_of, planes_of

    rng = np.random.default_rng(3)
    pts, labels = [], []
    for k in range(6):
        c = rng.uniform(0.3, 1.0, 3)
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        a = np.cross(n, [1.0, 0.0, 0.0])
        a /= np.linalg.norm(a)
        b = np.cross(n, a)
        m = 50 + 40 * k
        pts.append(c + rng.uniform(-0.03, 0.03, (m, 1)) * a + rng.uniform(-0.02, 0.02, (m, 1)) * b
                   + rng.normal(0, 2e-4, (m, 1)) * n)
        labels.append(np.full(m, k))
    p, lab = np.vstack(pts), np.concatenate(labels)
    lab[::11] = -1
    up = np.array([0.0, 0.0, 1.0])
    for k, (c, n) in enumerate(planes_of(p, lab, 6, up)):
        c1, n1 = plane_of(p[lab == k], up)
        assert np.allclose(c, c1, atol=1e-12) and np.allclose(n, n1, atol=1e-9)
        assert n @ up > 0

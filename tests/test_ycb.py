"""YCB objects: loader (both layouts, decomposition cache), bad input, the ``ycb`` scenario, shape
grasps, and physical removal of a hammer and a bottle. Nothing is downloaded: the real models are
the read-only test data at ../shared/ycb (tests using them skip when it is absent)."""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np
import pytest
from requires import require

from twin.errors import DataError, UsageError
from twin.geometry.box import Box
from twin.robot.sim_gripper import PINCH_GAP_OPEN_M
from twin.sim import physics, ycb
from twin.sim.mesh_surface import shape_of
from twin.sim.scenarios import SCENARIOS, layout, make_scenario
from twin.sim.scene import Scene
from twin.skill.grasp import GraspParams
from twin.skill.grasp_rank import plan_grasp

SHARED = Path(os.environ.get(ycb.ENV_DIR) or Path(__file__).resolve().parents[1] / "../shared/ycb").resolve()
needs_shared = pytest.mark.skipif(not (SHARED / "YcbHammer").is_dir(),
                                  reason=f"YCB test data not found at {SHARED} (set {ycb.ENV_DIR})")


def _box_hull(lo, hi) -> list[str]:
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    return [f"v {x} {y} {z}" for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)]


def _box_faces(base: int) -> list[str]:
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    return [f"f {' '.join(str(base + i + 1) for i in q)}" for q in quads]


def write_t_object(folder: Path, mass: float | None = 0.3) -> Path:
    """A T of two convex hulls (a 20x20x120 mm handle and an 80x20x20 mm head) as the decomposed
    layout: collision_vhacd.obj with two ``o`` blocks (+ model.urdf with the mass)."""
    folder.mkdir(parents=True)
    lines = ["o handle", *_box_hull((-0.01, -0.06, 0), (0.01, 0.06, 0.02)), *_box_faces(0),
             "o head", *_box_hull((-0.04, 0.06, 0), (0.04, 0.08, 0.02)), *_box_faces(8)]
    (folder / "collision_vhacd.obj").write_text("\n".join(lines) + "\n")
    if mass is not None:
        (folder / "model.urdf").write_text(
            f'<robot name="t"><link name="base"><inertial><mass value="{mass}"/></inertial></link></robot>')
    return folder


def test_loader_on_two_hull_mesh(tmp_path):
    write_t_object(tmp_path / "YcbTeeShape")
    m = ycb.load(tmp_path, "tee_shape")
    assert m.name == "tee_shape" and m.mass_source == "urdf" and len(m.hulls) == 2
    assert m.volume == pytest.approx(0.02 * 0.12 * 0.02 + 0.08 * 0.02 * 0.02, rel=1e-6)
    np.testing.assert_allclose(sorted(m.size), [0.02, 0.08, 0.14], atol=1e-6)  # tight box, longest first
    assert m.size[0] == pytest.approx(0.14)
    # MuJoCo: one geom per hull, total mass = URDF mass, body frame = box centre
    scene = Scene.build([m.spec("tee", (0.5, 0.0, -0.2), (1.0, 0.0, 0.0, 0.0))], with_robot=False)
    assert len(scene.geom_ids("tee")) == 2
    assert scene.model.body_mass[scene.body_id("tee")] == pytest.approx(0.3, rel=1e-6)
    pts = np.vstack([h.vertices for h in m.hulls])
    np.testing.assert_allclose(pts.min(axis=0), -0.5 * np.array(m.size), atol=1e-9)
    # the density option overrides the file's mass
    assert ycb.load(tmp_path, "YcbTeeShape", density=1000.0).mass == pytest.approx(1000.0 * m.volume)


def test_official_layout_decomposed_and_cached(tmp_path):
    require("coacd")
    src = write_t_object(tmp_path / "raw") / "collision_vhacd.obj"
    mesh_dir = tmp_path / "ycb" / "099_tee_shape" / "google_16k"
    mesh_dir.mkdir(parents=True)
    (mesh_dir / "textured.obj").write_text(src.read_text().replace("o head", "g head").replace("o handle", ""))
    m = ycb.load(tmp_path / "ycb", "tee_shape")
    cache = mesh_dir / "collision_coacd.obj"
    assert m.source == cache and cache.read_text().startswith("# coacd sha256=")
    assert m.visual == mesh_dir / "textured.obj" and m.mass_source == "density"
    assert len(m.hulls) >= 2, "a T needs two convex parts"
    # CoACD remeshes to a manifold first (50^3 voxels), which thickens thin parts a little
    assert m.volume == pytest.approx(0.02 * 0.12 * 0.02 + 0.08 * 0.02 * 0.02, rel=0.25)
    stamp = cache.stat().st_mtime_ns
    ycb._load.cache_clear()
    assert ycb.load(tmp_path / "ycb", "099_tee_shape").source == cache
    assert cache.stat().st_mtime_ns == stamp, "the cached decomposition must be reused"


def _read_only_block(tmp_path):
    mesh_dir = tmp_path / "ycb" / "098_block" / "google_16k"
    mesh_dir.mkdir(parents=True)
    (mesh_dir / "nontextured.obj").write_text("\n".join(_box_hull((0, 0, 0), (0.05, 0.03, 0.02)) + _box_faces(0)))
    return mesh_dir


def test_read_only_source_caches_elsewhere(tmp_path, monkeypatch):
    """A source folder that reports itself unwritable (os.access): the decomposition is cached in
    $CLUTTERNAV_CACHE_DIR. Simulated through os.access, so it runs as root too (root may write
    a chmod 555 folder, CI runs as root)."""
    require("coacd")
    mesh_dir = _read_only_block(tmp_path)
    monkeypatch.setenv(ycb.ENV_CACHE, str(tmp_path / "cache"))
    real_access = os.access
    monkeypatch.setattr(ycb.os, "access", lambda p, mode: False if Path(p) == mesh_dir else real_access(p, mode))
    m = ycb.load(tmp_path / "ycb", "block")
    assert m.source.parent == tmp_path / "cache" and not (mesh_dir / "collision_coacd.obj").exists()
    assert m.visual is None
    np.testing.assert_allclose(m.size, [0.05, 0.03, 0.02], atol=2e-3)


def test_read_only_mount_that_access_does_not_report_caches_elsewhere(tmp_path, monkeypatch):
    """A write beside the source that fails although os.access said yes (a read-only mount):
    the decomposition goes to the cache folder instead of failing the load."""
    require("coacd")
    mesh_dir = _read_only_block(tmp_path)
    monkeypatch.setenv(ycb.ENV_CACHE, str(tmp_path / "cache"))
    real_write = ycb._write

    def write(out, text):
        if out.parent == mesh_dir:
            raise OSError(30, "Read-only file system", str(out))
        return real_write(out, text)

    monkeypatch.setattr(ycb, "_write", write)
    m = ycb.load(tmp_path / "ycb", "block")
    assert m.source.parent == tmp_path / "cache" and not (mesh_dir / "collision_coacd.obj").exists()


def test_bad_inputs(tmp_path, monkeypatch):
    monkeypatch.delenv(ycb.ENV_DIR, raising=False)
    with pytest.raises(UsageError, match=r"--ycb-dir DIR or set CLUTTERNAV_YCB_DIR.*../shared/ycb"):
        ycb.resolve_dir(None)
    with pytest.raises(UsageError, match="does not exist"):
        ycb.resolve_dir(tmp_path / "nope")
    (tmp_path / "empty" / "readme_only").mkdir(parents=True)
    with pytest.raises(UsageError, match=r"no YCB meshes .* found: readme_only"):
        ycb.load(tmp_path / "empty", "hammer")
    write_t_object(tmp_path / "lib" / "YcbTeeShape")
    with pytest.raises(UsageError, match=r"unknown YCB object 'spoon' .* found: tee_shape"):
        ycb.load(tmp_path / "lib", "spoon")
    flat = tmp_path / "flat" / "YcbSheet"
    flat.mkdir(parents=True)
    (flat / "collision_vhacd.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n")
    with pytest.raises(DataError, match="has no volume"):
        ycb.load(tmp_path / "flat", "sheet")
    with pytest.raises(UsageError, match="density must be > 0"):
        ycb.load(tmp_path / "lib", "tee_shape", density=-1.0)
    with pytest.raises(UsageError, match="scenario 'clutter' takes no option ycb_dir"):
        layout("clutter", 0, ycb_dir=str(tmp_path / "lib"))
    with pytest.raises(UsageError, match="needs YCB object models"):
        layout("ycb", 0, n=2)
    assert "ycb" not in SCENARIOS  # the cuboid registry stays self-contained


@needs_shared
def test_loader_on_shared_ycb():
    expected = {"hammer": (9, 0.665), "mustard_bottle": (4, 0.603), "foam_brick": (1, 0.028),
                "gelatin_box": (1, 0.097)}
    assert set(expected) <= set(ycb.find_objects(SHARED))
    for name, (hulls, mass) in expected.items():
        m = ycb.load(SHARED, name)
        assert (len(m.hulls), m.mass, m.mass_source) == (hulls, pytest.approx(mass), "urdf")
        assert max(m.size) < 0.34 and min(m.size) > 0.02
    assert ycb.object_list("paper") == ("mustard_bottle", "foam_brick", "hammer")


@needs_shared
def test_ycb_scene_settles_and_steps_clean():
    sc = make_scenario("ycb", 0, 10, with_robot=False, ycb_dir=str(SHARED))
    scene = sc.scene
    assert sc.settled and len(scene.present) == 10 and sc.target in scene.present
    assert {scene.specs[n].kind for n in scene.present} <= {"mustard_bottle", "foam_brick", "hammer"}
    scene.wake()
    scene.step(500)
    mujoco.mj_forward(scene.model, scene.data)
    assert scene.warnings() == {}
    depth = min((scene.data.contact[i].dist for i in range(scene.data.ncon)), default=0.0)
    assert depth > -0.003, f"deepest penetration {depth * 1000:.1f} mm"
    for box in scene.true_boxes():
        assert box.points is not None and box.pos[2] > physics.TABLE_TOP_Z
        assert 0.0 < box.pos[0] < 1.0 and abs(box.pos[1]) < 0.55
    again = layout("ycb", 0, 10, ycb_dir=str(SHARED))
    np.testing.assert_allclose([o.pos for o in again.objects],
                               [o.pos for o in layout("ycb", 0, 10, ycb_dir=str(SHARED)).objects])
    hammer = layout("ycb", 0, 10, target="hammer", ycb_dir=str(SHARED), objects="hammer,foam_brick")
    assert hammer.target.startswith("hammer_")


def _tee_box(tmp_path: Path, yaw: float = 0.3) -> Box:
    m = ycb.load(write_t_object(tmp_path / "lib" / "YcbTee").parent, "tee")
    q = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
    pts, normals, com = shape_of(m.hulls)
    return Box("tee", np.array([0.5, 0.0, physics.TABLE_TOP_Z + 0.01]), np.array(m.size), np.array(q), pts,
               normals, com)


def test_shape_grasp_takes_the_handle_and_avoids_neighbours(tmp_path):
    box = _tee_box(tmp_path)
    params = GraspParams()
    assert params.max_width + 2 * params.open_margin <= PINCH_GAP_OPEN_M
    g, why = plan_grasp(box, [], params)
    assert g is not None, why
    assert g.width == pytest.approx(0.02, abs=0.002), "across the 20 mm handle, not the 80 mm head"
    assert g.open_gap <= PINCH_GAP_OPEN_M
    assert g.T_base_tcp[2, 3] - 0.5 * params.pad_height >= physics.TABLE_TOP_Z  # pads above the table
    # without points the same box is planned as a solid cuboid: across its 80 mm side, at its centre
    # (raised 3 cm: the tee is 2 cm thin, and the finger tips reach 18 mm past the pads, so a solid
    # cuboid that flat cannot be pinched on the table)
    g_box, _ = plan_grasp(Box("tee", box.pos + np.array([0.0, 0.0, 0.03]), box.size, box.quat), [], params)
    assert g_box is not None and g_box.width == pytest.approx(0.08, abs=1e-6)
    # a neighbour standing where the first grasp's finger A goes forces another slice (or none)
    p_a = g.fingers[0].centre.copy()
    p_a[2] = physics.TABLE_TOP_Z + 0.04
    blocker = Box("n", p_a, np.array([0.03, 0.03, 0.08]))
    g2, why2 = plan_grasp(box, [blocker], params)
    if g2 is None:
        assert why2 == "blocked"
    else:
        assert not np.allclose(g2.T_base_tcp, g.T_base_tcp)


@needs_shared
@pytest.mark.parametrize("obj", ["hammer", "mustard_bottle"])
def test_physical_removal_alone_on_the_table(obj):
    from twin.skill.rig import Rig

    rig = Rig.from_scenario(make_scenario("ycb", 0, 1, with_robot=True, ycb_dir=str(SHARED), objects=obj))
    name = rig.scene.present[0]
    assert name.startswith(obj)
    out = rig.remove(name, "physical")
    assert out.success, f"{out.outcome}: {out.message}"
    assert name in rig.scene.removed
    assert rig.last_skill is not None and rig.last_skill.grasp is not None
    assert rig.last_skill.grasp.width <= GraspParams().max_width
    assert rig.scene.warnings() == {}


@needs_shared
def test_mixed_pile_puts_ycb_objects_among_cuboids():
    sc = make_scenario("mixed", 3, 30, "hammer", with_robot=False, ycb_dir=str(SHARED))
    kinds = [sc.scene.specs[n].kind for n in sc.scene.present]
    assert len(kinds) == 30 and kinds.count("cuboid") == 20 and sc.settled
    assert sc.scene.specs[sc.target].kind == "hammer"
    boxes = sc.scene.true_boxes()
    assert all((b.points is None) == (sc.scene.specs[b.name].kind == "cuboid") for b in boxes)
    assert layout("mixed", 3, 30, "hammer", ycb_dir=str(SHARED)).target == sc.target  # same seed, same pile


@needs_shared
@pytest.mark.slow
@pytest.mark.parametrize("kind", ["mustard_bottle", "foam_brick", "hammer"])
def test_hardware_settings_with_ycb_objects(kind):
    from scipy.spatial import cKDTree

    from twin.skill.grasp import top_z
    from twin.skill.mesh_support import resting_on, surface

    c = np.array(physics.PILE_CENTER)
    rim = make_scenario("ycb_surface", 1, 12, kind, with_robot=False, ycb_dir=str(SHARED))
    boxes = {b.name: b for b in rim.scene.true_boxes()}
    t = boxes[rim.target]
    assert rim.scene.specs[rim.target].kind == kind
    assert not resting_on(t, [b for b in boxes.values() if b.name != t.name])  # on the surface, uncovered
    assert 0.06 < float(np.linalg.norm(t.pos[:2] - c)) < 0.30  # at the rim (a bottle may roll a little off)
    occluded = make_scenario("ycb_occluded", 1, 15, kind, with_robot=False, ycb_dir=str(SHARED))
    boxes = {b.name: b for b in occluded.scene.true_boxes()}
    t = boxes[occluded.target]
    assert float(np.linalg.norm(t.pos[:2] - c)) < 0.10 and top_z(t) < max(top_z(b) for b in boxes.values())
    assert resting_on(t, [b for b in boxes.values() if b.name != t.name])  # something lies on it
    perimeter = make_scenario("ycb_perimeter", 1, 10, kind, with_robot=False, ycb_dir=str(SHARED))
    boxes = {b.name: b for b in perimeter.scene.true_boxes()}
    t = boxes[perimeter.target]
    tree = cKDTree(surface(t))
    gaps = sorted(float(tree.query(surface(b))[0].min()) for n, b in boxes.items() if n != t.name)
    assert perimeter.scene.specs[perimeter.target].kind == kind and len(boxes) == 10
    assert gaps[0] < 0.03, gaps[:4]  # neighbours pulled in close to it (5-12 mm, then settled)
    assert not resting_on(t, [b for n, b in boxes.items() if n != t.name])

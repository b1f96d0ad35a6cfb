"""Grasping in dense piles: oriented-box geometry, the pinch model, candidate ranking, shallow
pinches, refusals, tilted boxes, pushes — and the top of the 30-cuboid clutter (slow)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from twin.geometry.box import Box
from twin.geometry.obb import OBB, penetration, retreat, stack
from twin.geometry.transforms import matrix_to_quat, quat_to_matrix, rotvec_to_matrix
from twin.robot.pinch_model import volumes_at
from twin.sim import physics
from twin.sim.compose import ObjectSpec
from twin.sim.scenarios import Scenario
from twin.sim.scene import Scene
from twin.skill.grasp import GraspParams, cuboid_candidates
from twin.skill.grasp_rank import plan_grasp, rank_grasps
from twin.skill.rig import Rig
from twin.skill.skill import SkillParams, remove_object

SIDE = 0.08
TOP = physics.TABLE_TOP_Z + SIDE


def _rig(specs: list[ObjectSpec], target: str) -> Rig:
    scene = Scene.build(specs, sleep=True)
    settled, t = scene.settle()
    return Rig.from_scenario(Scenario("test", 0, scene, target, settled, t))


def _grid(neighbour_height: float, pitch: float = SIDE + 0.001) -> list[ObjectSpec]:
    """A 3 x 3 grid of touching boxes; the centre (box_04) is SIDE tall, the others as given."""
    specs = []
    for k in range(9):
        i, j = divmod(k, 3)
        h = SIDE if k == 4 else neighbour_height
        specs.append(ObjectSpec(f"box_{k:02d}", (SIDE, SIDE, h),
                                (0.5 + (i - 1) * pitch, (j - 1) * pitch, physics.TABLE_TOP_Z + h / 2 + 0.0005)))
    return specs


# --- geometry ------------------------------------------------------------------------------
def _random_boxes(rng: np.random.Generator, n: int) -> list[OBB]:
    return [OBB(rng.uniform(-0.08, 0.08, 3), rotvec_to_matrix(rng.normal(size=3)), rng.uniform(0.01, 0.06, 3))
            for _ in range(n)]


def test_separating_axis_penetration_agrees_with_point_sampling():
    rng = np.random.default_rng(0)
    a, b = _random_boxes(rng, 150), _random_boxes(rng, 150)
    pen = np.diag(penetration(stack(a), stack(b)))
    for i in range(150):
        pts = a[i].centre + (rng.uniform(-1, 1, (3000, 3)) * a[i].half) @ a[i].R.T
        inside = np.all(np.abs((pts - b[i].centre) @ b[i].R) <= b[i].half, axis=1).any()
        if inside:  # a sampled point of A inside B: they intersect, SAT must agree
            assert pen[i] > 0
    assert 20 < int((pen > 0).sum()) < 140  # both cases exercised


def test_retreat_is_the_smallest_move_that_separates():
    rng = np.random.default_rng(1)
    a, b = _random_boxes(rng, 120), _random_boxes(rng, 120)
    u = np.array([0.0, 0.0, 1.0])
    r = np.diag(retreat(stack(a), stack(b), u))
    pen = np.diag(penetration(stack(a), stack(b)))
    checked = 0
    for i in np.flatnonzero(pen > 0):
        moved = OBB(a[i].centre + (r[i] + 1e-7) * u, a[i].R, a[i].half)
        short = OBB(a[i].centre + (r[i] - 1e-4) * u, a[i].R, a[i].half)
        assert penetration(stack([moved]), stack([b[i]]))[0, 0] <= 1e-9
        assert penetration(stack([short]), stack([b[i]]))[0, 0] > 0
        checked += 1
    assert checked > 20
    assert np.all(r[pen <= 0] == 0)


def test_pinch_volumes_bound_every_finger_geom_of_the_model():
    from twin.robot.sim_gripper import J1_CLOSED, J1_OPEN
    from twin.sim.assets import asset_path

    m = mujoco.MjModel.from_xml_path(str(asset_path("robotiq_3f")))
    d = mujoco.MjData(m)
    for position in (0, 90, 200):
        vol = volumes_at(position)
        q1 = J1_OPEN + position / 255 * (J1_CLOSED - J1_OPEN)
        for f in "abc":
            for k, q in ((1, q1), (2, 0.05 + 0.25 * (q1 - 0.0495)), (3, -0.06 - 1.25 * (q1 - 0.0495))):
                d.qpos[m.jnt_qposadr[m.joint(f"finger_{f}_joint_{k}").id]] = q
        mujoco.mj_kinematics(m, d)
        tcp = m.site("tcp").id
        R_t, p_t = d.site_xmat[tcp].reshape(3, 3), d.site_xpos[tcp]
        for i, f in enumerate("abc"):
            box = vol.fingers[i]
            for g in range(m.ngeom):
                name = m.geom(g).name
                if m.geom_contype[g] and (name.startswith(f"finger_{f}_") or name == f"pad_{f}"):
                    local = (d.geom_xpos[g] - p_t) @ R_t  # geom centre in the TCP frame
                    assert np.all(np.abs(local - box.centre) <= box.half + 1e-9), (position, name)
        assert vol.fingers[0].centre[0] > 0 > vol.fingers[1].centre[0]  # A on +x, B/C on -x
    assert volumes_at(0).gap > volumes_at(200).gap


def test_candidates_keep_the_pads_on_a_face_pair_and_the_approach_within_the_tilt_limit():
    R = rotvec_to_matrix([0.25, -0.15, 0.8])  # a tilted box (about 17°)
    box = Box("b", np.array([0.5, 0.0, -0.2]), np.array([0.07, 0.085, 0.08]), matrix_to_quat(R))
    params = GraspParams()
    cands = cuboid_candidates(box, params)
    assert len(cands) > 40
    for g in cands:
        x, z = g.T_base_tcp[:3, 0], g.T_base_tcp[:3, 2]
        assert abs(abs(x @ R[:, g.axis]) - 1.0) < 1e-9  # closing axis = a box axis: pads parallel to faces
        assert abs(x @ z) < 1e-9  # approach perpendicular to the closing axis
        assert np.degrees(g.tilt) <= np.degrees(params.max_tilt) + 1e-6
        assert g.width == pytest.approx(box.size[g.axis])
    own_up = R[:, int(np.argmax(np.abs(R[2, :])))]
    assert any(abs(abs(g.approach @ own_up) - 1) < 1e-6 for g in cands)  # along the box's own up axis
    assert {float(np.sign(g.T_base_tcp[:3, 0] @ R[:, g.axis])) for g in cands} == {1.0, -1.0}  # A on either face


def test_ranking_is_deterministic_and_prefers_the_free_side():
    me = Box("me", np.array([0.5, 0.0, physics.TABLE_TOP_Z + 0.04]), np.array([0.08, 0.08, 0.08]))
    wall = Box("wall", np.array([0.5 + 0.04 + 0.012, 0.0, physics.TABLE_TOP_Z + 0.04]), np.array([0.01, 0.3, 0.08]))
    a = rank_grasps(me, [wall])
    b = rank_grasps(me, [wall])
    assert [g.cost for g in a] == [g.cost for g in b]
    best = a[0]
    assert best.feasible
    # a 12 mm gap on +x is too narrow for a finger: the pinch closes across y instead
    assert abs(best.T_base_tcp[:3, 0] @ np.array([1.0, 0.0, 0.0])) < 0.3


# --- the skill on the twin -----------------------------------------------------------------
def test_a_box_boxed_in_on_four_sides_at_full_height_is_refused_without_crushing():
    rig = _rig(_grid(SIDE), "box_04")
    before = rig.scene.positions()
    g, why = plan_grasp(rig.scene.true_boxes(["box_04"])[0], rig.scene.true_boxes([f"box_{k:02d}" for k in range(9)
                                                                                    if k != 4]))
    assert g is None and why in ("blocked", "covered")
    out = rig.remove("box_04", "physical")
    assert not out.success and out.outcome in ("infeasible", "push_failed", "descent_blocked")
    moved = np.linalg.norm(rig.scene.positions() - before, axis=1)
    assert moved.max() < 0.003  # nothing shoved into the pile, nothing crushed
    assert "box_04" not in rig.scene.removed


def test_a_box_with_lower_neighbours_is_taken_by_a_shallow_pinch():
    rig = _rig(_grid(0.04), "box_04")
    before = {n: rig.scene.pos(n) for n in rig.scene.present if n != "box_04"}
    out = rig.remove("box_04", "physical")
    assert out.success, out.message
    grasp = rig.last_skill.grasp
    assert grasp is not None and grasp.depth < GraspParams().depths[0]  # shallower than the nominal pinch
    assert grasp.depth >= GraspParams().min_depth
    assert max(np.linalg.norm(rig.scene.pos(n) - p) for n, p in before.items()) < 0.005


@pytest.mark.parametrize("rotvec", [(0.25, 0.0, 0.0), (0.2, 0.2, 0.0)], ids=["about_x", "about_xy"])
def test_a_tilted_box_on_an_empty_table_is_lifted_without_slipping(rotvec):
    R = rotvec_to_matrix(list(rotvec))  # 14–16° off level, one side held up by a 2 cm shim
    raised = np.cross(np.array(rotvec), [0.0, 0.0, 1.0])  # the horizontal side that rotates up
    raised = -raised / np.linalg.norm(raised)
    where = np.array([0.5, 0.0]) + 0.032 * raised[:2] / np.max(np.abs(raised[:2]))
    shim = ObjectSpec("shim", (0.03, 0.03, 0.02), (float(where[0]), float(where[1]), physics.TABLE_TOP_Z + 0.0105))
    z = physics.TABLE_TOP_Z + 0.04 * float(np.sum(np.abs(R[2, :]))) + 0.004
    box = ObjectSpec("box_00", (0.08, 0.08, 0.08), (0.5, 0.0, z), tuple(matrix_to_quat(R)))  # type: ignore[arg-type]
    rig = _rig([shim, box], "box_00")
    R_now = quat_to_matrix(rig.scene.quat("box_00"))
    tilt = np.degrees(np.arccos(np.max(np.abs(R_now[2, :]))))
    assert tilt >= 10.0, f"the box settled at only {tilt:.1f}°"
    rel: dict[str, np.ndarray] = {}

    def grip_pose(name: str) -> None:  # the box in the TCP frame at the start of the lift and of the carry
        if name in ("lift", "carry"):
            T_tcp = rig.arm.T_base_tcp()
            T_obj = np.eye(4)
            T_obj[:3, :3], T_obj[:3, 3] = quat_to_matrix(rig.scene.quat("box_00")), rig.scene.pos("box_00")
            rel[name] = np.linalg.inv(T_tcp) @ T_obj

    rig.arm.ignore = {"box_00"}
    res = remove_object(rig.arm, rig.gripper, rig.scene.true_boxes(["box_00"])[0], rig.scene.true_boxes(["shim"]),
                        SkillParams(), track=lambda: rig.scene.pos("box_00"), on_phase=grip_pose)
    assert res.success, res.message
    g = res.grasp
    assert g is not None
    # the pads close along one of the tilted box's own axes as it stood when the grasp was
    # planned (flat on its faces), the approach perpendicular to it: tilted as far as that axis
    # is from horizontal (the box's pose after the removal is wherever it landed in the bin)
    assert np.max(np.abs(R_now.T @ g.T_base_tcp[:3, 0])) > 0.99
    assert np.degrees(g.tilt) >= np.degrees(np.arcsin(min(abs(g.T_base_tcp[2, 0]), 1.0))) - 1e-6
    slip = np.linalg.norm(rel["carry"][:3, 3] - rel["lift"][:3, 3])
    turn = np.degrees(np.arccos(np.clip((np.trace(rel["lift"][:3, :3].T @ rel["carry"][:3, :3]) - 1) / 2, -1, 1)))
    assert slip < 0.003 and turn < 3.0, f"slipped {slip * 1000:.1f} mm / {turn:.1f}° in the lift"


def test_bad_skill_parameters_are_refused_before_anything_moves():
    from twin.errors import UsageError
    from twin.robot.interface import MotionRejected
    from twin.skill.predict import PredictParams
    from twin.skill.push import PushParams

    with pytest.raises(UsageError, match="contact force"):
        SkillParams(contact_force=0.0)
    with pytest.raises(UsageError, match="push length"):
        PushParams(length=0.5)
    with pytest.raises(UsageError, match="push length"):
        PushParams(length=0.0)
    with pytest.raises(UsageError, match="candidate budget"):
        PredictParams(candidates=0)
    rig = _rig(_grid(0.04), "box_04")
    q0 = rig.arm.actual_q()
    goal = rig.arm.actual_tcp_pose()
    goal[2] -= 0.05
    for bad in (0.0, -3.0, float("nan")):
        with pytest.raises(MotionRejected, match="contact force"):
            rig.arm.move_until_contact(goal, 0.05, 1.0, bad)
    np.testing.assert_allclose(rig.arm.actual_q(), q0, atol=1e-9)
    assert rig.arm.executed == []


def test_cli_refuses_bad_skill_options_with_exit_code_2(tmp_path, capsys):
    from twin.cli import main

    cases = [
        (["remove", "--scenario", "stack", "--top", "--contact-force", "0"], "contact force"),
        (["remove", "--scenario", "stack", "--top", "--push-length", "0.4"], "push length"),
        (["remove", "--scenario", "stack", "--top", "--predict", "-1"], "--predict"),
        (["eval", "--scenarios", "stack", "--policies", "random", "--mode", "physical", "--predict", "-2",
          "--out", str(tmp_path / "a")], "--predict"),
        (["eval", "--scenarios", "stack", "--policies", "random", "--mode", "physical", "--push-length", "1",
          "--out", str(tmp_path / "b")], "push length"),
        (["eval", "--scenarios", "stack", "--policies", "random", "--mode", "physical", "--contact-force", "-1",
          "--out", str(tmp_path / "c")], "contact force"),
    ]
    for argv, what in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert what in err and len(err.splitlines()) == 1, err
    assert not any(tmp_path.iterdir())  # nothing written


@pytest.mark.slow
def test_top_of_the_thirty_cuboid_clutter_for_nineteen_of_twenty_seeds():
    wins = []
    for seed in range(20):
        rig = Rig.build("clutter", seed)
        wins.append(rig.remove_top().success)
    assert sum(wins) >= 19, wins

"""Grasps planned on the meshes, in piles: the paper's three YCB targets picked from inside a
12-object pile, a tilted mustard bottle picked along its own axis, the planner's antipodal and
material rules, and a slipping lift that is noticed and set down instead of dropped.

The piles use the read-only test data at ../shared/ycb (skipped when it is absent); the seeds
are the first of 6100.. whose pile holds an object of that kind that is not on top, has at least
two neighbours within 12 cm and a feasible pinch (the selection in `_inside`)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from test_ycb import SHARED, needs_shared

from twin.errors import UsageError
from twin.geometry.box import Box
from twin.geometry.transforms import matrix_to_quat, quat_to_matrix, rotvec_to_matrix
from twin.robot.pinch_model import pad_spans
from twin.sim import physics, ycb
from twin.sim.compose import ObjectSpec
from twin.sim.mesh_surface import shape_of
from twin.sim.scenarios import Scenario, make_scenario
from twin.sim.scene import Scene
from twin.sim.ycb import MeshScene
from twin.skill.grasp import GraspParams, top_z
from twin.skill.grasp_rank import plan_grasp, rank_grasps
from twin.skill.mesh_grasp import mesh_candidates
from twin.skill.removal import remove_physical
from twin.skill.rig import Rig
from twin.skill.skill import SkillParams

T = physics.TABLE_TOP_Z


def _inside(sc: Scenario, name: str) -> int:
    """How many objects stand within 12 cm (horizontally) of ``name``, which must not be the
    pile's top object."""
    boxes = {b.name: b for b in sc.scene.true_boxes()}
    assert max(boxes.values(), key=top_z).name != name, f"{name} is the top object"
    return sum(float(np.linalg.norm(b.pos[:2] - boxes[name].pos[:2])) < 0.12 for b in boxes.values()) - 1


@needs_shared
@pytest.mark.parametrize("kind, seed, name", [("mustard_bottle", 6101, "mustard_bottle_08"),
                                              ("foam_brick", 6100, "foam_brick_10"),
                                              ("hammer", 6100, "hammer_11")])
def test_each_paper_target_is_picked_from_inside_a_pile(kind, seed, name):
    sc = make_scenario("ycb", seed, 12, with_robot=True, ycb_dir=str(SHARED))
    assert sc.scene.specs[name].kind == kind and _inside(sc, name) >= 2
    rig = Rig.from_scenario(sc)
    out = rig.remove(name, "physical")
    assert out.success, f"{name}: {out.outcome} ({out.message})"
    assert name in rig.scene.removed
    skill = rig.last_skill
    assert skill is not None and all(a["status"] != "slipped" for a in skill.attempts)
    assert out.moved_far == 0 and out.disturbance_m < 0.03, f"pile moved {out.disturbance_m * 100:.1f} cm"


@needs_shared
def test_a_tilted_mustard_bottle_is_picked_along_its_own_axis():
    m = ycb.load(SHARED, "mustard_bottle")
    length, _, height = m.size
    a = np.radians(20.0)  # dropped with its long axis rising 20° towards a support it then leans on
    centre = (0.47, 0.0, T + 0.5 * length * np.sin(a) + 0.5 * height * np.cos(a) + 0.003)
    support = ObjectSpec("support", (0.08, 0.10, 0.08), (0.47 + 0.5 * length * np.cos(a) + 0.02, 0.0, T + 0.041))
    bottle = m.spec("mustard_bottle_00", centre, tuple(matrix_to_quat(rotvec_to_matrix([0, -a, 0]))))  # type: ignore[arg-type]
    scene = MeshScene.build([support, bottle], with_robot=True, sleep=True)
    settled, t = scene.settle()
    rig = Rig.from_scenario(Scenario("tilted", 0, scene, "mustard_bottle_00", settled, t))
    R = quat_to_matrix(scene.quat("mustard_bottle_00"))
    own = R[:, 2] * -np.sign(R[2, 2])  # the bottle's shortest axis, pointing down: its own approach
    assert np.degrees(np.arccos(abs(R[2, 2]))) > 25.0  # it rests tilted
    out = rig.remove("mustard_bottle_00", "physical")
    assert out.success, f"{out.outcome} ({out.message})"
    g = rig.last_skill.grasp if rig.last_skill else None
    assert g is not None and np.degrees(g.tilt) > 20.0
    assert np.degrees(np.arccos(min(1.0, float(g.approach @ own)))) < 5.0, "approach not along the bottle's axis"


def _upright(name: str) -> Box:
    """The YCB object ``name`` alone on the table in its box frame, with its surface samples."""
    m = ycb.load(SHARED, name)
    pts, normals, com = shape_of(m.hulls)
    return Box(name, np.array([0.5, 0.0, T + 0.5 * m.size[2]]), np.array(m.size), np.array([1.0, 0, 0, 0]),
               pts, normals, com)


@needs_shared
def test_mesh_pinches_close_on_material_with_opposed_normals():
    box = _upright("mustard_bottle")
    pts, normals = box.points, box.normals
    assert pts is not None and normals is not None
    cands = mesh_candidates(box, GraspParams())
    assert cands
    p = GraspParams()
    R = quat_to_matrix(box.quat)
    world = box.pos + pts @ R.T
    n_world = normals @ R.T
    for g in cands[:20]:
        local = (world - g.T_base_tcp[:3, 3]) @ g.T_base_tcp[:3, :3]  # points in the TCP frame
        band = np.abs(local[:, 2]) <= 0.5 * p.pad_height
        x = g.T_base_tcp[:3, 0]
        for k, (lo, hi) in enumerate(pad_spans()):
            on = band & (local[:, 1] >= lo) & (local[:, 1] <= hi)
            side = local[on, 0].max() if k == 0 else local[on, 0].min()
            touch = on & (np.abs(local[:, 0] - side) <= p.contact_tol)
            assert touch.any(), "a pad closes on air"
            n_mean = n_world[touch].mean(axis=0)
            n_mean /= np.linalg.norm(n_mean)
            # antipodal: inside the friction cone (the planner takes the contact from the whole finger span)
            assert (n_mean @ x if k == 0 else -(n_mean @ x)) >= np.cos(p.cone + np.radians(3.0))
        assert g.lever <= p.max_lever and 0.0 < g.contact <= 1.0
    # a bottle standing too wide for the pinch in every direction has no candidate across its width
    wide = replace(box, points=pts * np.array([1.0, 1.5, 1.5]))
    assert all(g.width <= p.max_width for g in mesh_candidates(wide, p))


@needs_shared
def test_candidates_of_an_unmoved_object_are_reused_and_the_ranking_cannot_change_them():
    from twin.skill import mesh_grasp

    box = _upright("hammer")
    p = GraspParams()
    first = mesh_candidates(box, p)
    planned = mesh_grasp._plan(box, p)  # what planning it afresh gives
    wall = Box("w", box.pos + np.array([0.0, 0.07, 0.0]), np.array([0.3, 0.02, 0.1]))
    rank_grasps(box, [wall], p)  # the ranking writes its verdicts and retreats into its candidates
    again = mesh_candidates(box, p)
    assert len(first) == len(again) == len(planned) > 0
    for a, b in zip(again, planned, strict=True):
        assert a is not b and np.array_equal(a.T_base_tcp, b.T_base_tcp)
        assert (a.feasible, a.retreat, a.depth, a.width) == (b.feasible, b.retreat, b.depth, b.width)
    moved = replace(box, pos=box.pos + np.array([0.001, 0.0, 0.0]))  # another pose: planned again
    assert not np.array_equal(mesh_candidates(moved, p)[0].T_base_tcp, first[0].T_base_tcp)


@needs_shared
def test_neighbours_are_met_on_their_surface_not_their_box():
    # a hammer lying beside a cuboid: its box overlaps the cuboid's finger room, its shape does not
    sc = make_scenario("ycb", 6100, 12, with_robot=False, ycb_dir=str(SHARED))
    boxes = {b.name: b for b in sc.scene.true_boxes()}
    target = boxes["hammer_11"]
    others = [o for n, o in boxes.items() if n != "hammer_11"]
    as_boxes = [replace(o, points=None, normals=None, com=None) for o in others]
    on_shape = [g for g in rank_grasps(target, others) if g.feasible]
    on_boxes = [g for g in rank_grasps(target, as_boxes) if g.feasible]
    assert len(on_shape) > len(on_boxes)
    assert plan_grasp(target, others)[0] is not None


def _bar_rig(density: float) -> tuple[Rig, Box]:
    spec = ObjectSpec("bar", (0.30, 0.05, 0.05), (0.5, 0.0, T + 0.026), density=density)
    scene = Scene.build([spec], sleep=True)
    settled, t = scene.settle()
    rig = Rig.from_scenario(Scenario("bar", 0, scene, "bar", settled, t))
    return rig, scene.true_boxes()[0]


def test_a_slipping_lift_is_noticed_and_set_down_not_dropped():
    """A 1.1 kg bar pinched 11 cm off its centre at the gripper's least force turns in the pinch
    as it lifts: with the probe the arm notices it in the first 2 cm and sets it down where it
    was; without it the same grasp is lifted and the bar lost ('dropped')."""
    out_of_place = {}
    for probe in (True, False):
        rig, box = _bar_rig(1500.0)
        start = rig.scene.pos("bar")
        g = next(c for c in rank_grasps(box, []) if c.feasible and abs(c.width - 0.05) < 1e-6 and c.tilt < 1e-3
                 and abs(c.shift) < 1e-6)
        T_off = g.T_base_tcp.copy()
        T_off[:3, 3] += 0.11 * quat_to_matrix(box.quat)[:, 0]
        p = replace(SkillParams(close_force=0, max_attempts=1), push=None, tip=None,
                    slip=SkillParams().slip if probe else None)
        out, skill = remove_physical(rig.scene, rig.arm, rig.gripper, "bar", box, [], p,
                                     candidates=[replace(g, T_base_tcp=T_off)])
        out_of_place[probe] = float(np.linalg.norm(rig.scene.pos("bar") - start))
        if probe:
            assert out.outcome == "slipped" and skill.attempts[0]["status"] == "slipped", out
            assert "slipped in the first 2 cm" in skill.attempts[0]["message"]
            R = quat_to_matrix(rig.scene.quat("bar"))
            assert abs(R[2, 2]) > np.cos(np.radians(3.0)), "set down level"
        else:
            assert out.outcome == "dropped", out
    assert out_of_place[True] < 0.01 < out_of_place[False]


def test_a_pinch_beyond_the_default_lever_closes_harder_and_holds():
    """A 1.9 kg bar pinched 10 cm off its centre (beyond the default search's 6 cm lever limit):
    closed with the skill's usual force it turns in the pinch and is set down; closed with the
    lever force (`twin.skill.pick.grip_force`, the 3F's full 60 N: about twice the friction
    torque) it rises with the fingers."""
    from twin.skill.pick import grip_force

    outcomes = {}
    for lever_force in (SkillParams().close_force, 255):
        rig, box = _bar_rig(2500.0)
        g = next(c for c in rank_grasps(box, []) if c.feasible and abs(c.width - 0.05) < 1e-6 and c.tilt < 1e-3
                 and abs(c.shift) < 1e-6)
        T_off = g.T_base_tcp.copy()
        T_off[:3, 3] += 0.10 * quat_to_matrix(box.quat)[:, 0]
        p = replace(SkillParams(max_attempts=1, lever_force=lever_force), push=None, tip=None)
        far = replace(g, T_base_tcp=T_off, lever=0.10)
        assert grip_force(far, p) == lever_force and grip_force(g, p) == p.close_force  # g: lever 0 (a cuboid)
        out, _ = remove_physical(rig.scene, rig.arm, rig.gripper, "bar", box, [], p, candidates=[far])
        outcomes[lever_force] = out.outcome
    assert outcomes == {SkillParams().close_force: "slipped", 255: "success"}, outcomes
    with pytest.raises(UsageError, match="lever_force"):
        SkillParams(lever_force=300)


def test_a_held_grasp_passes_the_probe():
    """The same bar pinched at its centre at full force rises with the fingers: no slip."""
    rig, _ = _bar_rig(1500.0)
    out = rig.remove("bar", "physical", params=SkillParams(close_force=255))
    assert out.success, f"{out.outcome} ({out.message})"
    skill = rig.last_skill
    assert skill is not None and [a["status"] for a in skill.attempts] == ["picked"]

"""A planned push touches what it pushes: the closed pinch's slanted fingers lead with the part
level with the box (not the knuckle 3.5 cm further out), a mesh object is met where its surface
lies (not where its box does), and on the real model a lone box and a lone mustard bottle move by
about the planned shove.

Before this was measured, pushes were planned with the whole finger's hull: the TCP started so far
out that the tips stopped short of a low box and nothing moved (measured on validation piles:
0 mm for 32 mm planned)."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest
from test_ycb import SHARED, needs_shared

from twin.geometry.box import Box
from twin.robot.pinch_model import finger_corners, tip_lead, volumes_at
from twin.sim import physics, ycb
from twin.sim.scenarios import Scenario
from twin.sim.ycb import MeshScene
from twin.skill.push import STEP, Pusher, execute_push, lead, plan_push
from twin.skill.rig import Rig
from twin.skill.skill import SkillParams, _ready

T = physics.TABLE_TOP_Z


def test_the_lead_is_the_front_of_the_fingers_up_to_the_box_height():
    corners, tip = finger_corners(255), volumes_at(255).tip_z
    hull = max(f.centre[0] + f.half[0] for f in volumes_at(255).fingers)
    low, high = lead(corners, tip, 0.02), lead(corners, tip, 0.3)
    assert low == pytest.approx(tip_lead(255), abs=1e-6)  # the distal phalanx and pad
    assert high == pytest.approx(hull, abs=1e-6)  # everything up to the knuckle
    assert hull - low > 0.03  # the knuckle stands over 3 cm ahead of the tip
    fronts = [lead(corners, tip, h) for h in np.arange(0.0, 0.16, 0.01)]
    assert all(b >= a - 1e-12 for a, b in pairwise(fronts))  # the fingers slant outwards
    P = Pusher.closed()
    assert P.ahead(0.021) == pytest.approx(lead(corners, tip, 0.025), abs=1e-9)  # rounded up to the next STEP
    assert STEP == pytest.approx(0.005)


def _half_solid(offset: float) -> Box:
    """A 20 × 6 × 4 cm box whose material is only a 6 cm cube-ish block centred ``offset`` m along
    its x: surface samples of that block, on a 5 mm grid."""
    from twin.skill.mesh_support import surface

    block = Box("block", np.array([offset, 0.0, 0.0]), np.array([0.06, 0.06, 0.04]))
    pts = surface(block, spacing=0.005)
    return Box("m", np.array([0.5, 0.0, T + 0.02]), np.array([0.20, 0.06, 0.04]), points=pts)


def test_a_mesh_object_is_met_where_its_material_is_not_at_its_box():
    P = Pusher.closed()
    b = _half_solid(-0.07)  # material from x = -0.10 to -0.04 (box frame); the box reaches +0.10
    z = float(b.pos[2])  # tips at mid-height
    n = np.array([1.0, 0.0, 0.0])  # pushed along -x from the +x side, on the line through the block
    through = np.array([0.5 - 0.07, 0.0, z])
    got = P.reach(b, through, n, z, 0.17, z + 0.02)
    assert got == pytest.approx(0.03 + float(P.ahead(0.02)), abs=0.003)  # the block's face, 3 cm out
    as_box = P.reach(Box("c", b.pos, b.size), through, n, z, 0.17, z + 0.02)
    assert as_box is not None and as_box - got > 0.13  # its box would have put the pusher 14 cm out
    # across the box (along -y) where there is no material: the push would sweep past, no start
    assert P.reach(b, np.array([0.57, 0.0, z]), np.array([0.0, 1.0, 0.0]), z, 0.03, z + 0.02) is None


def _push_and_measure(rig: Rig, name: str) -> tuple[float, float]:
    boxes = {b.name: b for b in rig.scene.true_boxes()}
    box = boxes.pop(name)
    p = SkillParams()
    push = plan_push(box, list(boxes.values()), p.push, p.grasp, explore=True)
    assert push is not None and push.pushed == name
    _ready(rig.gripper)
    res, shoved = execute_push(rig.arm, rig.gripper, push, p)
    assert res.ok, res.message
    assert shoved == pytest.approx(push.shove, abs=0.003)  # the fingers travelled the whole shove
    moved = rig.scene.true_boxes([name])[0].pos - box.pos
    return float(moved @ push.direction), push.shove


def test_a_planned_push_moves_a_lone_box_by_about_its_shove():
    rig = Rig.build("stack", 0, 1)
    name = rig.scene.present[0]
    along, shove = _push_and_measure(rig, name)
    assert 0.8 * shove <= along <= 1.3 * shove, f"moved {along * 1000:.1f} mm of {shove * 1000:.0f} mm planned"


@needs_shared
def test_a_planned_push_moves_a_lone_mustard_bottle():
    m = ycb.load(SHARED, "mustard_bottle")
    bottle = m.spec("mustard_bottle_00", (0.5, 0.0, T + 0.5 * m.size[2] + 0.003), (1.0, 0.0, 0.0, 0.0))
    scene = MeshScene.build([bottle], with_robot=True, sleep=True)
    settled, t = scene.settle()
    rig = Rig.from_scenario(Scenario("lone", 0, scene, "mustard_bottle_00", settled, t))
    along, shove = _push_and_measure(rig, "mustard_bottle_00")
    assert along >= 0.6 * shove, f"moved {along * 1000:.1f} mm of {shove * 1000:.0f} mm planned"

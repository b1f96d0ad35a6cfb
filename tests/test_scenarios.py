"""Scenario generators: counts, sizes, density, placement, contacts and determinism."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from twin.errors import UsageError
from twin.sim import physics
from twin.sim.scenarios import SCENARIOS, SIDE_RANGE, layout

EXPECTED = {"clutter": 30, "pyramid": 30, "stack": 10, "wall": 30, "hw_surface": 12, "hw_occluded": 15,
            "hw_perimeter": 12, "covered": 3}
WORKSPACE_X, WORKSPACE_Y = (0.0, 1.0), (-0.55, 0.55)  # on the table, inside the camera view


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_scenario_contents(scenario_factory, name):
    sc = scenario_factory(name, 0)
    scene = sc.scene
    assert sc.settled, f"{name} did not settle within the time limit"
    assert len(scene.present) == EXPECTED[name]
    assert sc.target in scene.present
    m = scene.model
    for box in scene.true_boxes():
        assert np.all(box.size >= SIDE_RANGE[0] - 1e-9) and np.all(box.size <= SIDE_RANGE[1] + 1e-9)
        mass = m.body_mass[scene.body_id(box.name)]
        assert mass == pytest.approx(physics.OBJECT_DENSITY * np.prod(box.size), rel=1e-6)
        # above the table and inside the workspace
        assert box.pos[2] > physics.TABLE_TOP_Z + 0.02
        assert WORKSPACE_X[0] < box.pos[0] < WORKSPACE_X[1] and WORKSPACE_Y[0] < box.pos[1] < WORKSPACE_Y[1]
    assert scene.warnings() == {}


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_no_interpenetration_after_settling(scenario_factory, name):
    scene = scenario_factory(name, 0).scene
    mujoco.mj_forward(scene.model, scene.data)
    depths = [scene.data.contact[i].dist for i in range(scene.data.ncon)]
    assert min(depths, default=0.0) > -0.002, f"deepest penetration {min(depths) * 1000:.2f} mm"


@pytest.mark.parametrize("name", ["clutter", "pyramid", "wall"])
def test_same_seed_same_poses_other_seed_different(scenario_factory, name):
    from twin.sim.scenarios import make_scenario

    a = scenario_factory(name, 0).scene.positions()
    b = make_scenario(name, 0, with_robot=False).scene.positions()
    c = scenario_factory(name, 1).scene.positions()
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-3


def test_clutter_object_count_and_target_choice():
    lay = layout("clutter", 3, n=12, target="box_04")
    assert len(lay.objects) == 12 and lay.target == "box_04"
    assert layout("wall", 5).target == layout("wall", 5).target


@pytest.mark.parametrize("kwargs, match", [
    (dict(name="heap", seed=0), "unknown scenario 'heap'; allowed: clutter, pyramid, stack, wall"),
    (dict(name="pyramid", seed=0, n=12), "supports 30..30 objects, got 12"),
    (dict(name="clutter", seed=0, n=0), "supports 1..40 objects, got 0"),
    (dict(name="stack", seed=0, target="box_99"), "unknown target 'box_99'"),
])
def test_bad_scenario_arguments(kwargs, match):
    with pytest.raises(UsageError, match=match):
        layout(**kwargs)


def test_wall_target_is_embedded(scenario_factory):
    sc = scenario_factory("wall", 0)
    boxes = {b.name: b for b in sc.scene.true_boxes()}
    t = boxes[sc.target]
    above = [b for b in boxes.values() if b.pos[2] > t.pos[2] + 0.04 and np.hypot(*(b.pos[:2] - t.pos[:2])) < 0.05]
    assert above, "the wall's target must have a box on top of it"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_hardware_settings_put_the_target_where_the_paper_says(scenario_factory, seed):
    from twin.skill.grasp import covering
    from twin.skill.grasp_rank import plan_grasp

    def split(name: str) -> tuple[object, list]:
        sc = scenario_factory(name, seed)
        boxes = sc.scene.true_boxes()
        target = next(b for b in boxes if b.name == sc.target)
        return target, [b for b in boxes if b.name != sc.target]

    # surface: on top at the rim of the pile, nothing on it, graspable at once
    t, rest = split("hw_surface")
    centre = np.mean([b.pos[:2] for b in rest], axis=0)
    assert not covering(t, rest)
    assert np.linalg.norm(t.pos[:2] - centre) > 0.06
    assert plan_grasp(t, rest)[0] is not None
    # occluded: on the table under several layers
    t, rest = split("hw_occluded")
    assert t.pos[2] < physics.TABLE_TOP_Z + 0.05 and len(covering(t, rest)) >= 2
    assert plan_grasp(t, rest)[0] is None
    # perimeter: one layer, three neighbours closer than a finger, the fourth side open
    t, rest = split("hw_perimeter")
    assert all(b.pos[2] < physics.TABLE_TOP_Z + 0.05 for b in rest)
    gaps = sorted(float(np.max(np.abs(b.pos[:2] - t.pos[:2]) - 0.5 * (b.size[:2] + t.size[:2]))) for b in rest)
    assert gaps[2] < 0.02 < gaps[3]  # 3 neighbours within 2 cm (a finger is 22 mm), then open space
    assert plan_grasp(t, rest)[0] is None

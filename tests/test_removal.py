"""The removal skill on the twin: single cuboids, the top of a clutter, infeasible grasps,
deletion vs physical disturbance, determinism and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from twin.errors import UsageError
from twin.sim import physics
from twin.sim.compose import ObjectSpec
from twin.sim.scenarios import Scenario, make_scenario
from twin.sim.scene import Scene
from twin.skill.grasp import top_z
from twin.skill.rig import Rig


def single_box_rig(side: float) -> Rig:
    z = physics.TABLE_TOP_Z + side / 2 + 0.001
    spec = ObjectSpec("box_00", (side, side * 0.95, side), (0.5, 0.05, z))
    scene = Scene.build([spec], sleep=True)
    settled, t = scene.settle()
    return Rig.from_scenario(Scenario("single", 0, scene, "box_00", settled, t))


@pytest.mark.parametrize("side", [0.070, 0.080, 0.090])
def test_single_cuboid_is_picked_and_dropped_in_the_bin(side):
    rig = single_box_rig(side)
    out = rig.remove("box_00", "physical")
    assert out.success, f"{side * 1000:.0f} mm cuboid: {out.outcome} ({out.message})"
    assert "box_00" in rig.scene.removed
    assert rig.last_skill is not None and rig.last_skill.grasp is not None
    # pads on a pair of vertical faces: the width is one of the horizontal sides
    assert min(abs(rig.last_skill.grasp.width - w) for w in (side, side * 0.95)) < 1e-6


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_top_of_the_clutter_is_removed(seed):
    rig = Rig.build("clutter", seed)
    out = rig.remove(rig.top_object(), "physical")
    assert out.success, f"seed {seed}: {out.outcome} ({out.message})"
    assert out.disturbance_m < 0.05  # an exposed top object comes out cleanly


def test_covered_object_is_infeasible_without_any_motion():
    rig = Rig.build("stack", 0)
    bottom = min(rig.scene.true_boxes(), key=top_z).name
    q0 = rig.arm.actual_q()
    t0 = rig.scene.time
    before = rig.scene.positions()
    out = rig.remove(bottom, "physical")
    assert not out.success and out.outcome == "infeasible"
    assert np.max(np.abs(rig.arm.actual_q() - q0)) < 1e-4
    assert rig.arm.executed == []  # no motion was even planned into execution
    np.testing.assert_allclose(rig.scene.positions(), before, atol=1e-3)
    assert rig.scene.time - t0 < 2.0  # only the settle check ran


def test_delete_and_physical_disturbance_of_the_top_object_are_of_the_same_order():
    rig = Rig.build("clutter", 0)
    name = rig.top_object()
    snap = rig.scene.snapshot()
    deleted = rig.remove(name, "delete")
    rig.scene.restore(snap)
    rig2 = Rig.build("clutter", 0)
    physical = rig2.remove(name, "physical")
    assert physical.success
    assert deleted.moved == physical.moved == 0
    # both small: the exposed top object leaves the rest of the pile nearly where it was
    assert deleted.disturbance_m < 0.03 and physical.disturbance_m < 0.03
    assert "ground-truth centroids" in physical.measured


def test_same_seed_same_outcome():
    a = Rig.build("clutter", 3)
    b = Rig.build("clutter", 3)
    name = a.top_object()
    oa, ob = a.remove(name, "physical"), b.remove(name, "physical")
    assert (oa.outcome, oa.moved) == (ob.outcome, ob.moved)
    assert oa.disturbance_m == pytest.approx(ob.disturbance_m, abs=1e-12)
    assert oa.sim_time_s == pytest.approx(ob.sim_time_s, abs=1e-9)


def test_bad_objects_are_refused():
    sc = make_scenario("stack", 0, with_robot=False)
    with pytest.raises(UsageError, match="unknown object 'box_99'"):
        sc.scene.check_object("box_99")
    sc.scene.delete("box_09")
    with pytest.raises(UsageError, match="already removed"):
        sc.scene.delete("box_09")


def test_remove_cli_json_and_bad_input(tmp_path, capsys):
    import json

    from twin.cli import main

    assert main(["remove", "--scenario", "stack", "--seed", "0", "--top", "--mode", "delete", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("object", "mode", "success", "outcome", "disturbance_m", "moved", "sim_time_s", "wall_time_s"):
        assert key in out
    assert out["object"] == "box_09" and out["success"]
    assert main(["remove", "--scenario", "stack", "--object", "box_42", "--mode", "delete"]) == 2
    assert "unknown object 'box_42'" in capsys.readouterr().err
    rrd = tmp_path / "nope" / "x.rrd"
    assert main(["remove", "--scenario", "stack", "--top", "--rrd", str(rrd)]) == 2
    assert not rrd.exists()


def test_top_of_the_ten_box_stack_is_removed():
    # 0.8 m above the table, at the edge of the reach: the skill lifts less and transits by movej
    rig = Rig.build("stack", 1000)
    out = rig.remove(rig.top_object(), "physical")
    assert out.success, f"{out.outcome} ({out.message})"
    assert out.moved == 0

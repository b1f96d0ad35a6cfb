"""`twin.skill.extended_search`: the second grasp search, in the ranking, the offer and the skill.

The case: the top object of the 12-object YCB pile of seed 6009 (a validation seed), a hammer
whose default pinches all land a finger in what it rests on. The extended search finds a pinch on
its handle farther from the centre of mass, which the twin's arm and gripper then execute.
"""

from __future__ import annotations

import argparse

import numpy as np
import pytest
from test_ycb import SHARED, needs_shared

from twin.commands.skill_args import add_skill_args, skill_from_args
from twin.rl.observe import truth_observation
from twin.rl.offer import FailureMemory, Feasibility, offer
from twin.sim.scenarios import make_scenario
from twin.skill.extended_search import LEVER, SHOVE, TILT, extended_search
from twin.skill.grasp import GraspParams
from twin.skill.grasp_rank import rank_grasps
from twin.skill.rig import Rig
from twin.skill.skill import SkillParams

SEED = 6009


def test_the_extended_search_widens_levers_tilts_and_shoves_and_keeps_wider_settings() -> None:
    p = GraspParams()
    w = extended_search(p)
    assert (w.max_lever, w.max_tilt, w.mesh_push, w.max_push) == (LEVER, TILT, SHOVE, SHOVE)
    assert set(p.mesh_tilts) < set(w.mesh_tilts) and max(w.mesh_tilts) > max(p.mesh_tilts)
    assert (w.depths, w.cone, w.yield_tilt, w.min_depth) == (p.depths, p.cone, p.yield_tilt, p.min_depth)
    mine = GraspParams(max_lever=0.12, max_tilt=np.radians(70.0))  # a user's wider settings stay
    assert extended_search(mine).max_lever == 0.12 and extended_search(mine).max_tilt == np.radians(70.0)
    assert SkillParams().extended == w and SkillParams(extended_search=False).extended is None


def test_no_extended_search_on_the_command_line_turns_it_off() -> None:
    ap = argparse.ArgumentParser()
    add_skill_args(ap)
    assert skill_from_args(ap.parse_args([]))[0].extended_search
    assert not skill_from_args(ap.parse_args(["--no-extended-search"]))[0].extended_search


@pytest.fixture(scope="module")
def top() -> tuple[object, str]:
    sc = make_scenario("ycb", SEED, 12, with_robot=True, ycb_dir=str(SHARED))
    return sc, Rig.from_scenario(sc).top_object()


@needs_shared
def test_the_extended_search_finds_a_pinch_the_default_one_refuses_and_the_offer_has_it(top) -> None:
    sc, name = top
    boxes = {b.name: b for b in sc.scene.true_boxes()}
    me, others = boxes[name], [b for n, b in boxes.items() if n != name]
    default = rank_grasps(me, others, GraspParams())
    assert default and not any(g.feasible for g in default)
    wide = [g for g in rank_grasps(me, others, extended_search(GraspParams())) if g.feasible]
    assert wide
    beyond = [g for g in wide if g.lever > GraspParams().max_lever or g.tilt > GraspParams().max_tilt + 1e-6
              or max(g.pushes.values(), default=0.0) > GraspParams().mesh_push]
    assert beyond, "every pinch of the extended search lies inside the default limits"

    names = list(boxes)
    obs = truth_observation(names, boxes, (), name)
    memory = FailureMemory()
    for i, n in enumerate(names):  # everything else failed before: the top object alone is left to offer
        if n != name:
            memory.add(obs, i)
    slot = names.index(name)
    stuck_offer, why = offer(obs, Feasibility(GraspParams()), memory, "physical")
    assert not stuck_offer.any() and why.startswith("no remaining object")
    offered, why = offer(obs, Feasibility(GraspParams(), extended=extended_search(GraspParams())), memory, "physical")
    assert why == "" and list(np.flatnonzero(offered)) == [slot]


@needs_shared
@pytest.mark.parametrize("wide", [True, False])
def test_the_skill_removes_it_with_the_extended_search_and_refuses_it_without(wide: bool) -> None:
    sc = make_scenario("ycb", SEED, 12, with_robot=True, ycb_dir=str(SHARED))
    rig = Rig.from_scenario(sc)
    name = rig.top_object()
    out = rig.remove(name, "physical", params=SkillParams(push=None, tip=None, extended_search=wide))
    skill = rig.last_skill
    assert skill is not None
    if wide:
        assert out.success, f"{out.outcome} ({out.message})"
        assert skill.search == "extended" and all(a["search"] == "extended" for a in skill.attempts)
        assert out.moved_far == 0 and out.disturbance_m < 0.03
    else:
        assert out.outcome == "infeasible" and skill.search == "default" and not skill.attempts

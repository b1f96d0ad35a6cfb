"""`twin.rl.offer.FailureMemory`: a failed object is not offered again in an unchanged
neighbourhood, and after a removal that pushed first and failed no further push is offered for
it in the pile that push left (`FailureMemory.add_after`, `FailureMemory.push_spent`)."""

from __future__ import annotations

import numpy as np

from twin.geometry.box import Box
from twin.rl.observe import Observation, truth_observation
from twin.rl.offer import FailureMemory


def cube(name: str, x: float, y: float, side: float = 0.05) -> Box:
    return Box(name, np.array([x, y, side / 2]), np.full(3, side))


def pile(**at: tuple[float, float]) -> Observation:
    boxes = {n: cube(n, *xy, side=0.08 if n == "big" else 0.05) for n, xy in at.items()}
    return truth_observation(list(boxes), boxes, (), None)


BEFORE = {"me": (0.5, 0.0), "left": (0.5, 0.07), "right": (0.5, -0.07)}


def test_a_failed_object_stays_refused_until_a_neighbour_moves() -> None:
    before = pile(**BEFORE)
    memory = FailureMemory()
    memory.add(before, 0)
    assert list(memory.blocked(before)) [:3] == [True, False, False]
    nudged = pile(**{**BEFORE, "left": (0.5, 0.075)})  # 5 mm: the same neighbourhood
    assert memory.blocked(nudged)[0]
    moved = pile(**{**BEFORE, "left": (0.5, 0.09)})  # 2 cm: changed, so it is offered again
    assert not memory.blocked(moved)[0] and not memory.entries


def test_after_a_push_and_a_failure_no_push_is_offered_in_the_pile_it_left() -> None:
    """The removal pushed ``me`` 4 cm and a neighbour with it, then found no pinch. The changed
    neighbourhood forgets the failure (a grasp may be offered if the settled pile has one), but
    the pile the push left is remembered: no second push there until something moves again."""
    before = pile(**BEFORE)
    after = pile(me=(0.54, 0.0), left=(0.54, 0.07), right=(0.5, -0.07))
    memory = FailureMemory()
    memory.add(before, 0)
    memory.add_after(before, 0, after)
    assert not memory.blocked(after)[0]  # the failure's own neighbourhood changed
    spent = memory.push_spent(after)
    assert spent[0] and not spent[1:].any()
    later = pile(me=(0.54, 0.0), left=(0.54, 0.07), right=(0.5, -0.10))  # a neighbour moved 3 cm since
    assert not memory.push_spent(later)[0] and not memory.spent


def test_add_after_takes_only_an_object_of_the_same_size_within_reach() -> None:
    before = pile(**BEFORE)
    swapped = pile(big=(0.52, 0.0), left=(0.5, 0.07), right=(0.5, -0.07))  # 8 cm where `me` was: another object
    memory = FailureMemory()
    memory.add_after(before, 0, swapped)
    assert not memory.spent
    gone = pile(me=(0.5, 0.06), left=(0.5, 0.12), right=(0.5, -0.07))  # 6 cm away: beyond a push
    memory.add_after(before, 0, gone)
    assert not memory.spent


def test_the_offer_gives_no_second_push_for_an_object_a_push_failed_and_says_why() -> None:
    """The pile of `test_push_space`'s carried-end case: its target has no pinch but a push opens
    one, so with everything else failed it is offered (pushable) — until a push was spent on it in
    this very pile; then the episode is stuck and `why_stuck` names the spent push."""
    from test_push_space import cube as mesh_pile_cube
    from test_push_space import l_shape

    from twin.rl.offer import Feasibility, offer, why_stuck
    from twin.skill.grasp import GraspParams
    from twin.skill.push import PushParams

    boxes = {b.name: b for b in [
        mesh_pile_cube("T", (0.5, 0.0, 0.02)),
        Box("B", np.array([0.655, 0.0, 0.025]), np.array([0.26, 0.10, 0.05])),
        Box("other", np.array([0.53, 0.2, 0.025]), np.array([0.10, 0.10, 0.05])),
        Box("plank", np.array([0.545, 0.165, 0.06]), np.array([0.04, 0.27, 0.02])),
        mesh_pile_cube("w1", (0.5, -0.045, 0.02)), mesh_pile_cube("w2", (0.5, 0.045, 0.02)),
        l_shape("ell", (0.32, -0.15, 0.02))]}  # within the offer's 25 cm: a mesh pile
    names = list(boxes)
    obs = truth_observation(names, boxes, (), "T")
    feas = Feasibility(GraspParams(), PushParams(length=0.08))
    memory = FailureMemory()
    for i, n in enumerate(names):
        if n != "T":
            memory.add(obs, i)
    offered, why = offer(obs, feas, memory, "physical")
    assert why == "" and list(np.flatnonzero(offered)) == [0]
    memory.add_after(obs, 0, obs)  # a push and a failure that left the pile as it was
    offered, why = offer(obs, feas, memory, "physical")
    assert not offered.any() and why.startswith("no remaining object")
    assert why_stuck(obs, feas, memory)["T"].endswith("a push for it failed, nothing around it changed since")


def test_an_episode_step_that_pushed_and_failed_spends_the_push_one_that_did_not_push_does_not() -> None:
    """`twin.rl.episode.EpisodeResult.record` is where a step's outcome enters the memory."""
    from twin.rl.episode import EpisodeResult, StepRecord

    before = pile(**BEFORE)
    after = pile(me=(0.54, 0.0), left=(0.54, 0.07), right=(0.5, -0.07))
    res = EpisodeResult("clutter", 0, "p", "physical", "truth", "", success=False, removals=0, attempts=0,
                        failures={}, disturbance_m=0.0, moved=0, sim_time_s=0.0, wall_time_s=0.0)
    for pushed, spent in ((False, 0), (True, 1)):
        memory = FailureMemory()
        out = {"success": False, "outcome": "infeasible", "disturbance_m": 0.0, "moved": 0, "pushed": pushed}
        res.record(StepRecord(0, "me", None, out, 3), before, memory, after)
        assert len(memory.entries) == 1 and len(memory.spent) == spent
    assert res.failures == {"infeasible": 2} and res.pushes == 1

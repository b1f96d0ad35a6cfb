"""`twin.rl.offer.FailureMemory`: a failed object is not offered again in an unchanged
neighbourhood — the one before the step and, after a removal that pushed first, the one the
push left (`FailureMemory.add_after`)."""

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


def test_after_a_push_and_a_failure_the_pile_it_left_is_remembered_too() -> None:
    """The removal pushed ``me`` 4 cm and a neighbour with it, then found no pinch: without
    `add_after` the changed neighbourhood would offer ``me`` again at once (the loop of push and
    fail); with it ``me`` waits until something around it changes from there."""
    before = pile(**BEFORE)
    after = pile(me=(0.54, 0.0), left=(0.54, 0.07), right=(0.5, -0.07))
    plain = FailureMemory()
    plain.add(before, 0)
    assert not plain.blocked(after)[0]  # the loop
    memory = FailureMemory()
    memory.add(before, 0)
    memory.add_after(before, 0, after)
    assert memory.blocked(after)[0] and not memory.blocked(after)[1:].any()
    later = pile(me=(0.54, 0.0), left=(0.54, 0.07), right=(0.5, -0.10))  # a neighbour moved 3 cm since
    assert not memory.blocked(later)[0]


def test_add_after_takes_only_an_object_of_the_same_size_within_reach() -> None:
    before = pile(**BEFORE)
    swapped = pile(big=(0.52, 0.0), left=(0.5, 0.07), right=(0.5, -0.07))  # 8 cm where `me` was: another object
    memory = FailureMemory()
    memory.add_after(before, 0, swapped)
    assert not memory.entries
    gone = pile(me=(0.5, 0.06), left=(0.5, 0.12), right=(0.5, -0.07))  # 6 cm away: beyond a push
    memory.add_after(before, 0, gone)
    assert not memory.entries

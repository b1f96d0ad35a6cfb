"""What an episode offers the policy at each step, and when it is stuck (pure, on observations).

* **Graspable** (`Feasibility.graspable`): slots whose object has a feasible pinch candidate
  from the observed boxes (`twin.skill.grasp_rank.plan_grasp`). A verdict is cached per object under
  the exact poses of it and of its neighbours within ``NEAR`` (to 1 mm / 0.01 in the
  quaternion): most of a pile does not move between two removals.
* **Pushable** (`Feasibility.pushable`): when nothing is graspable, slots for which a push
  would open a grasp (`twin.skill.push.plan_push`) or a leaning box (the object or a neighbour)
  can be tipped onto a stable face (`twin.skill.tip.plan_tip`), cached the same way.
* **Graspable in the extended search** (`Feasibility.extended_graspable`, ``extended`` set): when nothing
  is graspable or pushable, slots with a feasible candidate in `twin.skill.extended_search`'s
  extended search (the skill tries it after a push or tip, before an exploring push).
* **Failed, nothing changed** (`FailureMemory`): an object whose removal failed is not offered
  again until its neighbourhood changed: a neighbour within ``NEAR`` moved by more than
  ``moved`` or appeared or vanished. Objects carry no identity in perception, so a failed
  object is recognised by its centre (within ``same``). A removal that pushed first and then
  failed changed the neighbourhood itself: the object is also remembered as it lies after the
  failure (`FailureMemory.add_after`), and no push or exploring move is offered for it again
  until that neighbourhood changes (a grasp still is, should the settled pile offer one): no
  loop of push and fail.

`offer` combines them: graspable and not failed; else (physical mode) pushable and not failed
(nor pushed in vain);
else graspable in the extended search and not failed; else movable by an exploring push
(`Feasibility.explorable`: the object itself pushed where it has most room, no grasp predicted
after it) and not failed (nor pushed in vain); else stuck, with the reason. In delete mode (no grasp at all) a step
with nothing graspable offers every object not failed, as the paper's deletion can take anything.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from twin.geometry.box import Box
from twin.rl.observe import Observation
from twin.skill.grasp import GraspParams

NEAR = 0.25  # m, horizontal radius of an object's neighbourhood


def neighbours(boxes: list[Box | None], i: int) -> list[Box]:
    """The boxes within `NEAR` (horizontally) of slot ``i``'s box."""
    me = boxes[i]
    assert me is not None
    return [b for j, b in enumerate(boxes)
            if b is not None and j != i and float(np.linalg.norm(b.pos[:2] - me.pos[:2])) < NEAR]


def _key(me: Box, near: list[Box]) -> tuple:
    def pose(b: Box) -> tuple:
        return (*np.round(np.asarray(b.pos) * 1000).astype(int), *np.round(np.asarray(b.quat) * 100).astype(int),
                *np.round(np.asarray(b.size) * 1000).astype(int))

    return (pose(me), tuple(sorted(pose(b) for b in near)))


def _best_is_feasible(ranked: list) -> bool:
    """Whether a ranking (best first, `twin.skill.grasp_rank.rank_grasps`) has a feasible pinch."""
    return bool(ranked) and bool(ranked[0].feasible)


@dataclass
class Feasibility:
    """Cached graspability and pushability verdicts (see the module docstring)."""

    params: GraspParams | None = None
    push: object | None = None  # twin.skill.push.PushParams; None: never push
    ref_yaw: float = 0.0  # rad, the TCP yaw the ranking prefers (orders candidates, never changes a verdict)
    tip: object | None = None  # twin.skill.tip.TipParams; None: never tip
    extended: GraspParams | None = None  # the extended search's parameters (twin.skill.extended_search); None: none
    _grasp: dict[tuple, bool] = field(default_factory=dict)
    _push: dict[tuple, bool] = field(default_factory=dict)
    _ranked: dict[tuple, list] = field(default_factory=dict)
    _explore: dict[tuple, bool] = field(default_factory=dict)
    _extended: dict[tuple, bool] = field(default_factory=dict)

    def graspable(self, obs: Observation) -> np.ndarray:
        return self._judge(obs, self._grasp, self._can_grasp)

    def ranked(self, me: Box, near: list[Box]) -> list:
        """``me``'s pinch candidates ranked among ``near`` (`twin.skill.grasp_rank.rank_grasps`,
        which reads only neighbours within its own radius), cached like the verdicts."""
        from twin.skill.grasp_rank import rank_grasps

        key = _key(me, near)
        if key not in self._ranked:
            self._ranked[key] = rank_grasps(me, near, self.params, self.ref_yaw)
        return self._ranked[key]

    def _can_grasp(self, me: Box, near: list[Box]) -> bool:
        return _best_is_feasible(self.ranked(me, near))

    def grasp_verdict(self, me: Box, near: list[Box]) -> bool:
        """Whether ``me`` can be grasped among its neighbours ``near`` (cached as `graspable`)."""
        key = _key(me, near)
        if key not in self._grasp:
            self._grasp[key] = self._can_grasp(me, near)
        return self._grasp[key]

    def extended_graspable(self, obs: Observation) -> np.ndarray:
        """Slots whose object has a feasible candidate in the extended search (none when ``extended`` is None)."""
        from twin.skill.grasp_rank import rank_grasps

        if self.extended is None:
            return np.zeros(len(obs.valid), bool)
        ext = self.extended

        def verdict(me: Box, near: list[Box]) -> bool:
            return _best_is_feasible(rank_grasps(me, near, ext, self.ref_yaw))

        return self._judge(obs, self._extended, verdict)

    def pushable(self, obs: Observation) -> np.ndarray:
        from twin.skill.push import PushParams, plan_push
        from twin.skill.tip import TipParams, plan_tip

        if self.push is None and self.tip is None:
            return np.zeros(len(obs.valid), bool)
        pp, tp = self.push, self.tip
        assert pp is None or isinstance(pp, PushParams)
        assert tp is None or isinstance(tp, TipParams)

        def movable(me: Box, near: list[Box]) -> bool:
            return ((pp is not None and plan_push(me, near, pp, self.params) is not None)
                    or (tp is not None and plan_tip(me, near, tp, self.params) is not None))

        return self._judge(obs, self._push, movable)

    def explorable(self, obs: Observation) -> np.ndarray:
        """Slots whose object an exploring push can move (`twin.skill.push.plan_push`, ``explore``):
        the last resort before an episode is stuck."""
        from twin.skill.push import PushParams, plan_push

        if not isinstance(self.push, PushParams):
            return np.zeros(len(obs.valid), bool)
        pp = self.push
        return self._judge(obs, self._explore, lambda me, near: plan_push(me, near, pp, self.params, True) is not None)

    def _judge(self, obs: Observation, cache: dict[tuple, bool], verdict: object) -> np.ndarray:
        out = np.zeros(len(obs.valid), bool)
        for i in np.flatnonzero(obs.valid):
            me = obs.boxes[i]
            if me is None:
                continue
            near = neighbours(obs.boxes, int(i))
            key = _key(me, near)
            if key not in cache:
                cache[key] = bool(verdict(me, near))  # type: ignore[operator]
            out[i] = cache[key]
        return out


@dataclass
class FailureMemory:
    """Failed objects and the neighbourhood they failed in (see the module docstring);
    ``spent``: objects a push was spent on before the removal failed, in the pile it left."""

    same: float = 0.02  # m: a detection this close to a failed centre is that object
    moved: float = 0.01  # m: a neighbour that moved more than this changed the neighbourhood
    entries: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    spent: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)

    def add(self, obs: Observation, slot: int) -> None:
        self.entries.extend(_entry(obs, slot))

    def add_after(self, before: Observation, slot: int, after: Observation, reach: float = 0.05,
                  size_tol: float = 0.015) -> None:
        """A removal of slot ``slot``'s object of ``before`` pushed and then failed: remember the
        object as ``after`` (the pile once that removal is over) shows it, so that no further
        push or exploring move is offered for it until its neighbourhood changes from there
        (`push_spent`) — a grasp still is, should the settled pile offer one. The object is the
        detection nearest its old centre within ``reach`` m (the default push shoves by 32 mm:
        `twin.skill.push.PushParams`; after a longer ``--push-length`` it may lie beyond) whose
        extents match to ``size_tol`` m; none: nothing is added."""
        me = before.boxes[slot]
        if me is None:
            return
        size = np.sort(np.asarray(me.size, float))

        def alike(b: Box) -> bool:
            return not np.any(np.abs(np.sort(np.asarray(b.size, float)) - size) > size_tol)

        found = self._find(after, np.asarray(me.pos, float), reach, alike)
        if found is not None:
            self.spent.extend(_entry(after, found))

    def blocked(self, obs: Observation) -> np.ndarray:
        """Slots that failed before in an unchanged neighbourhood; entries whose neighbourhood
        changed are forgotten (the object may be tried again)."""
        out, self.entries = self._unchanged(obs, self.entries)
        return out

    def push_spent(self, obs: Observation) -> np.ndarray:
        """Slots whose last removal pushed and failed, in the pile as it left them (`add_after`)."""
        out, self.spent = self._unchanged(obs, self.spent)
        return out

    def _unchanged(self, obs: Observation, entries: list[tuple[np.ndarray, np.ndarray]]
                   ) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
        out = np.zeros(len(obs.valid), bool)
        keep = []
        for centre, before in entries:
            slot = self._find(obs, centre)
            if slot is None:
                continue  # gone (removed, or moved away: a new object as far as we know)
            now = np.array([b.pos for b in neighbours(obs.boxes, slot)]).reshape(-1, 3)
            if _same_set(before, now, self.moved):
                out[slot] = True
                keep.append((centre, before))
        return out, keep

    def _find(self, obs: Observation, centre: np.ndarray, within: float | None = None,
              accept: Callable[[Box], bool] | None = None) -> int | None:
        """The slot whose box is nearest ``centre`` within ``within`` m (default ``same``) among
        those ``accept`` takes (default all), or None."""
        best, slot = self.same if within is None else within, None
        for i in np.flatnonzero(obs.valid):
            b = obs.boxes[i]
            if b is None or (accept is not None and not accept(b)):
                continue
            if (d := float(np.linalg.norm(np.asarray(b.pos) - centre))) <= best:
                best, slot = d, int(i)
        return slot


def _entry(obs: Observation, slot: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Slot ``slot``'s centre and its neighbours' centres (none when the slot is empty)."""
    me = obs.boxes[slot]
    if me is None:
        return []
    near = np.array([b.pos for b in neighbours(obs.boxes, slot)]).reshape(-1, 3)
    return [(np.asarray(me.pos, float).copy(), near)]


def _same_set(a: np.ndarray, b: np.ndarray, tol: float) -> bool:
    if len(a) != len(b):
        return False
    if len(a) == 0:
        return True
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1)
    return bool(np.all(d.min(axis=1) <= tol) and np.all(d.min(axis=0) <= tol))


def why_stuck(obs: Observation, feas: Feasibility, memory: FailureMemory) -> dict[str, str]:
    """For an episode that is stuck: every remaining object (its true name, else ``slot_k``) and
    why it is not offered — failed before with nothing around it changed, or why no pinch is
    feasible (`twin.skill.grasp_rank.plan_grasp`: covered, blocked, palm, too_wide) and that no
    push or tip opens one (or that one was spent on it: `FailureMemory.add_after`)."""
    from twin.skill.grasp_rank import plan_grasp

    blocked, spent = memory.blocked(obs), memory.push_spent(obs)
    out = {}
    for i in np.flatnonzero(obs.valid):
        me = obs.boxes[i]
        if me is None:
            continue
        name = obs.names[i] or f"slot_{int(i)}"
        if blocked[i]:
            out[name] = "failed before, nothing around it changed"
            continue
        _, why = plan_grasp(me, neighbours(obs.boxes, int(i)), feas.params)
        wider = " (nor in the extended search)" if feas.extended is not None else ""
        moves = ("a push for it failed, nothing around it changed since" if spent[i]
                 else "no push or tip can move it")
        out[name] = f"no pinch ({why or 'feasible, refused by the policy'}){wider}; {moves}"
    return out


def offer(obs: Observation, feas: Feasibility, memory: FailureMemory, mode: str,
          feasibility: bool = True) -> tuple[np.ndarray, str]:
    """The slots offered to the policy, and "" or why the episode is stuck."""
    untried = obs.valid & ~memory.blocked(obs)
    if not untried.any():
        return untried, "every remaining object failed and nothing around it changed"
    if not feasibility:
        return untried, ""
    graspable = feas.graspable(obs) & untried
    if graspable.any():
        return graspable, ""
    if mode == "delete":
        return untried, ""
    movable = untried & ~memory.push_spent(obs)  # no second push for what a push just failed
    pushable = feas.pushable(obs) & movable
    if pushable.any():
        return pushable, ""
    extended = feas.extended_graspable(obs) & untried
    if extended.any():
        return extended, ""
    explorable = feas.explorable(obs) & movable
    if explorable.any():
        return explorable, ""
    return explorable, "no remaining object can be grasped, pushed or tipped"

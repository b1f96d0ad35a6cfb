"""Make room for a pinch when none is feasible: push (`twin.skill.push`), else tip (`twin.skill.tip`).

`make_room` plans a push (a shove of the object or of an unloaded neighbour standing on a face,
after which the object's best grasp is cheapest) and a tip (a leaning or edge-standing box turned
onto a stable face by a push above its centre of mass) and runs the one whose predicted grasp
afterwards is cheaper (a tip that only lays the object flat ranks after any that opens a grasp).
When neither helps, an *exploring* push of the object itself (the admissible one that leaves it
with the most room, `twin.skill.push.plan_push`'s ``explore``) changes the pile so the next
observation may offer something new: the episode ends ``stuck`` only when no move is left.
The chosen move runs on the action interface, then the boxes are observed again (``reobserve``; without it the boxes are
dead-reckoned: the pushed box shifted by how far it was shoved, the tipped box at its predicted
landing pose). The record says what was done (``kind`` ``push`` or ``tip``) and how it went.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from twin.geometry.box import Box
from twin.robot.interface import Arm, Gripper
from twin.skill.push import apply_push, execute_push, plan_push
from twin.skill.tip import Tip, execute_tip, plan_tip

Reobserve = Callable[[], tuple[Box, list[Box]]]


@dataclass
class Room:
    """The boxes after the move, its record (None: nothing was tried) and a failure message
    ("" when the move ran)."""

    box: Box
    others: list[Box]
    record: dict[str, Any] | None = None
    failed: str = ""


def apply_tip(tip: Tip, box: Box, others: list[Box]) -> tuple[Box, list[Box]]:
    """Dead reckoning: the boxes with the tipped one at its predicted landing pose."""
    def moved(b: Box) -> Box:
        return replace(b, pos=tip.landed.pos, quat=tip.landed.quat) if b.name == tip.push.pushed else b

    return moved(box), [moved(o) for o in others]


def make_room(arm: Arm, gripper: Gripper, box: Box, others: list[Box], p: Any,
              phase: Callable[[str], None], reobserve: Reobserve | None, explore_last: bool = True) -> Room:
    """Push or tip for ``box`` with `twin.skill.skill.SkillParams` ``p`` (module docstring);
    ``explore_last=False`` leaves out the exploring push (the skill tries its extended grasp search
    in between, then `explore`)."""
    push = plan_push(box, others, p.push, p.grasp) if p.push is not None else None
    tip = plan_tip(box, others, p.tip, p.grasp) if getattr(p, "tip", None) is not None else None
    if push is not None and (tip is None or push.cost_after <= tip.push.cost_after):
        phase("push")
        res, shoved = execute_push(arm, gripper, push, p)
        record = {"kind": "push", **push.to_json(), "ok": res.ok, "message": res.message,
                  "shoved_m": round(shoved, 4)}
        if not res.ok:
            return Room(box, others, record, res.message)
        box, others = reobserve() if reobserve is not None else apply_push(push, box, others, shoved)
        return Room(box, others, record)
    if tip is None:
        return explore(arm, gripper, box, others, p, phase, reobserve) if explore_last else Room(box, others)
    phase("tip")
    res, shoved = execute_tip(arm, gripper, tip, p, p.tip)
    record = {**tip.to_json(), "ok": res.ok, "message": res.message, "shoved_m": round(shoved, 4)}
    if not res.ok and shoved <= 0.0:
        return Room(box, others, record, res.message)
    # a tip that stalled after turning the box still changed the pile: observe it again
    box, others = reobserve() if reobserve is not None else apply_tip(tip, box, others)
    return Room(box, others, record)


def explore(arm: Arm, gripper: Gripper, box: Box, others: list[Box], p: Any,
            phase: Callable[[str], None], reobserve: Reobserve | None) -> Room:
    """The exploring push of ``box`` (module docstring), or nothing (``record`` None) when no
    push is admissible or ``p.push`` is None."""
    move = plan_push(box, others, p.push, p.grasp, explore=True) if p.push is not None else None
    if move is None:
        return Room(box, others)
    phase("push")
    res, shoved = execute_push(arm, gripper, move, p)
    record = {"kind": "explore", **move.to_json(), "ok": res.ok, "message": res.message,
              "shoved_m": round(shoved, 4)}
    if not res.ok and shoved <= 0.0:
        return Room(box, others, record, res.message)
    box, others = reobserve() if reobserve is not None else apply_push(move, box, others, shoved)
    return Room(box, others, record)

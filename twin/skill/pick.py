"""One pinch candidate tried on the arm: approach, guarded descent, close, lift, check — and the
carry to the bin. Written against the action interface (`Arm`, `Gripper`) only.

`try_pick` (all poses UR ``[x, y, z, rx, ry, rz]`` in the base frame):

1. open the pinch to the candidate's ``open_gap`` (the object's width plus a margin per side, no
   wider: the fingers must fit the gaps), rise to a hover height with the finger tips above the
   pile, ``move_l`` across to hover over the pre-grasp (falling back to ``move_j_pose`` where
   the arm offers it and the line cannot be followed), then down to the pre-grasp ``approach``
   back along the candidate's approach axis;
2. descend along the approach with ``move_until_contact`` (``contact_force``): fingers may touch
   and shove neighbours that yield, but a finger landing on something stops the arm. What the
   skill does depends on how the guarded move ended (`twin.robot.interface.Guarded`):
   ``ARRIVED`` — close; ``CONTACT`` — close there if the pads are still ``min_depth`` deep on the
   object (a shallow pinch), else back out to the pre-grasp: ``descent_blocked``; ``HELD_UP``
   (stopped short without the contact force: a link or the palm resting on something, or the
   path lost) and ``BACKOFF_FAILED`` (the tool may still press on what it met) — never close
   there: back out to the pre-grasp (``held_up`` / ``descent_blocked``, the next candidate is
   tried), and when even that fails the removal ends as a ``collision``;
3. close with ``close_force`` (`grip_force`: a pinch beyond the default search's lever limit
   closes with ``lever_force``); the gripper's own object detection must report contact (else
   ``grasp_missed``);
4. lift: the first ``slip.probe`` m slowly, watched for a slip (`twin.skill.slip`: fingers that close on,
   an object that moves against them — then it is set down where it was: ``slipped``), then
   ``lift`` straight up — more if the object's bottom would not yet clear the pile —
   (halved down to 5 cm when out of reach); the object must still be
   held (gripper status and, when given, ``track`` — the object's position, ground truth in the
   twin — must rise with the TCP), else ``dropped``.

`carry_to_bin` moves over the bin (``move_j_pose`` fallback), lowers, opens and backs off; if
the bin is out of reach it puts the object back where it was lifted from.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from twin.geometry.transforms import T_to_pose
from twin.robot.interface import Arm, Gripper, Guarded, MotionFailure, MotionResult
from twin.skill.grasp import Grasp
from twin.skill.slip import probe_lift, set_down

MIN_LIFT = 0.05  # m; the shortest lift tried when the full one is out of reach
CARRY_MAX_Z = 0.35  # m (base frame); the bin is not reachable higher up (0.65 m above the table)
PICKED, BLOCKED, SKIPPED, FAILED = "picked", "descent_blocked", "unreachable", "failed"
SLIPPED = "slipped"  # the grasp slipped in the first centimetres and was set down (twin.skill.slip)


@dataclass(frozen=True)
class Attempt:
    """What one candidate did: ``status`` (PICKED, BLOCKED, SKIPPED, FAILED), the removal's
    failure ``reason`` and ``message``, and (when picked) the TCP pose the lift started from."""

    status: str
    reason: str = ""
    message: str = ""
    lift_from: np.ndarray | None = None
TIP_BELOW_TCP = 0.02  # m, the open finger tips reach this far past the TCP (twin.robot.pinch_model: 14–18 mm)


def fail_reason(res: MotionResult) -> str:
    if res.failure in (MotionFailure.COLLISION, MotionFailure.PROTECTIVE_STOP):
        return "collision"
    return "unreachable"


def refused(res: MotionResult) -> bool:
    """A motion refused before it moved (unreachable, a joint limit, a planned collision)."""
    return not res.ok and res.duration_s == 0.0 and res.failure in (
        MotionFailure.UNREACHABLE, MotionFailure.JOINT_LIMIT, MotionFailure.COLLISION)


def _transit(arm: Arm, pose: np.ndarray, speed: float, accel: float) -> MotionResult:
    res = arm.move_l(pose, speed, accel)
    move_j_pose = getattr(arm, "move_j_pose", None)  # UR's movej to a pose, where the arm offers it
    if refused(res) and move_j_pose is not None:
        res = move_j_pose(pose)
    return res


def try_pick(arm: Arm, gripper: Gripper, g: Grasp, p: Any, track: Callable[[], np.ndarray] | None,
             phase: Callable[[str], None], pile_top: float, bottom: float) -> Attempt:
    """Run steps 1–4 for candidate ``g`` with `twin.skill.skill.SkillParams` ``p``: status `PICKED`
    (held and lifted), `BLOCKED` (backed out after a contact, a held-up or a failed back-off: the
    arm free to try another candidate), `SKIPPED`
    (the pre-grasp is refused by the planner, nothing moved but a rise), or `FAILED` with the
    removal's failure reason.

    ``pile_top`` (m, base z): the highest top of the other objects; transits keep the finger tips
    ``p.clearance_z`` above it (the arm's IK avoids the pile with its links and palm, not with
    the fingers), and the lift raises the object's lowest point (``bottom``, m) as high."""
    T = g.T_base_tcp
    pre = T.copy()
    pre[:3, 3] -= p.approach * g.approach
    hover = pre.copy()
    hover[2, 3] = max(pre[2, 3], pile_top + p.clearance_z + TIP_BELOW_TCP)
    pre_open = p.gap_to_position(min(g.open_gap, 0.1247))
    phase("approach")
    gripper.move(pre_open, 255, p.close_force, wait=False)
    now = np.asarray(arm.actual_tcp_pose(), float)
    res = MotionResult.success(0.0)
    if now[2] < hover[2, 3] - 1e-3:  # rise first: a straight line up-and-over could sweep the pile
        res = arm.move_l([now[0], now[1], hover[2, 3], *now[3:]], p.speed, p.accel)
        if not res.ok and not refused(res):  # refused (e.g. at the edge of the reach): movej instead
            return Attempt(FAILED, fail_reason(res), f"rise: {res.message}")
    res = _transit(arm, T_to_pose(hover), p.speed, p.accel)
    step = "transit"
    if res.ok and hover[2, 3] > pre[2, 3] + 1e-4:
        res, step = arm.move_l(T_to_pose(pre), p.speed, p.accel), "down to the pre-grasp"
    if not res.ok:
        return Attempt(SKIPPED if refused(res) else FAILED, fail_reason(res), f"{step}: {res.message}")
    gripper.move(pre_open, 255, p.close_force, wait=True)
    phase("descend")
    res = arm.move_until_contact(T_to_pose(T), p.approach_speed, p.accel, p.contact_force)
    if res.guarded is None and not res.ok:  # refused before it moved, or the link failed
        if refused(res):  # planned, not met: the arm is still at the pre-grasp
            return Attempt(SKIPPED, fail_reason(res), f"descent: {res.message}")
        arm.move_l(T_to_pose(pre), p.approach_speed, p.accel)
        return Attempt(FAILED, fail_reason(res), f"descent: {res.message}")
    if res.guarded in (Guarded.HELD_UP, Guarded.BACKOFF_FAILED):  # never close where the arm is stuck
        back = arm.move_l(T_to_pose(pre), p.approach_speed, p.accel)
        if not back.ok:
            return Attempt(FAILED, "collision", f"descent {res.guarded}: {res.message}; back out: {back.message}")
        why = "held_up" if res.guarded == Guarded.HELD_UP else "descent_blocked"
        return Attempt(BLOCKED, why, f"descent {res.guarded}: {res.message}")
    if res.guarded == Guarded.CONTACT:
        reached = g.depth - float((T[:3, 3] - np.asarray(arm.actual_tcp_pose())[:3]) @ g.approach)
        if reached < p.grasp.min_depth:
            back = arm.move_l(T_to_pose(pre), p.approach_speed, p.accel)
            if not back.ok:
                return Attempt(FAILED, fail_reason(back), back.message)
            return Attempt(BLOCKED, "descent_blocked", f"{res.message}; pads {reached * 1000:.0f} mm deep")
    phase("close")
    st = gripper.move(255, p.close_speed, grip_force(g, p), wait=True)
    if not st.object_held:
        gripper.move(p.open_position, 255, p.close_force, wait=True)
        arm.move_l(T_to_pose(pre), p.approach_speed, p.accel)
        return Attempt(FAILED, "grasp_missed", f"gripper reports no object (detection {st.detection})")
    z0 = track()[2] if track is not None else None
    phase("lift")
    now_T = np.asarray(arm.actual_tcp_pose(), float)
    if getattr(p, "slip", None) is not None:  # the first centimetres, watched (twin.skill.slip)
        check = probe_lift(arm, gripper, p.slip, p.accel, track)
        if check.slipped:
            phase("set down")
            set_down(arm, gripper, now_T, T_to_pose(pre), p.approach_speed, p.accel, p.open_position, p.close_force)
            return Attempt(SLIPPED, "slipped", check.message)
    clear = pile_top + p.clearance_z - bottom  # the object's bottom above the pile
    lift, res = max(p.lift, clear), MotionResult.failed(MotionFailure.UNREACHABLE, "no lift tried")
    while True:
        res = arm.move_l([*now_T[:2], now_T[2] + lift, *now_T[3:]], p.approach_speed, p.accel)
        if res.ok or res.failure != MotionFailure.UNREACHABLE or lift <= MIN_LIFT:
            break
        lift = max(lift / 2, MIN_LIFT)  # near the top of the reach (a tall stack): lift less
    if not res.ok:
        return Attempt(FAILED, fail_reason(res), f"lift: {res.message}")
    if not gripper.status().object_held:
        return Attempt(FAILED, "dropped", "gripper lost the object during the lift")
    if track is not None and z0 is not None:
        rise = track()[2] - z0
        if rise < lift - p.rise_tol:
            return Attempt(FAILED, "dropped", f"object rose {rise * 100:.1f} cm of the TCP's {lift * 100:.0f} cm")
    return Attempt(PICKED, lift_from=now_T)


def carry_to_bin(arm: Arm, gripper: Gripper, p: Any, phase: Callable[[str], None],
                 put_back: np.ndarray | None = None) -> tuple[str, str]:
    """Carry the held object over the bin and release it; ``("", "")`` or (reason, message).
    When the bin cannot be reached and ``put_back`` (the pose the lift started from) is given,
    the object is lowered back there and released instead of being carried off in the hand."""
    phase("carry")
    drop = np.array(p.drop_pose, float)
    above_drop = drop.copy()
    above_drop[2] = max(drop[2], min(float(arm.actual_tcp_pose()[2]), CARRY_MAX_Z))
    res = _transit(arm, above_drop, p.speed, p.accel)
    if not res.ok:
        if put_back is not None and refused(res):
            phase("put back")
            lifted = np.asarray(arm.actual_tcp_pose(), float)
            down = arm.move_l(put_back, p.approach_speed, p.accel)
            gripper.move(p.open_position, 255, p.close_force, wait=True)
            arm.move_l(lifted, p.approach_speed, p.accel)
            where = "put back where it was" if down.ok else f"released after {down.message}"
            return fail_reason(res), f"carry: {res.message}; {where}"
        return fail_reason(res), f"carry: {res.message}"
    res = arm.move_l(drop, p.speed, p.accel)
    if not res.ok:
        return fail_reason(res), f"lower into the bin: {res.message}"
    phase("release")
    gripper.move(p.open_position, 255, p.close_force, wait=True)
    phase("retreat")
    arm.move_l(above_drop, p.speed, p.accel)
    return "", ""


def grip_force(g: Grasp, p: Any) -> int:
    """The force request (0–255) that closes on candidate ``g`` under skill parameters ``p``.

    A pinch holds gravity's torque about its closing axis x only by friction: fingers B and C
    press at y = ±d (d ≈ 34 mm, `twin.robot.pinch_model.pad_spans`) with about half the grip
    force F each, so the torque it resists grows with F,

        τ_max ≈ 2 · μ · (F/2) · d = μ · F · d,   needed: m · g · lever.

    The skill does not know the mass (perception has none), so a grasp whose ``lever`` lies
    within the default search's limit (``p.grasp.max_lever``, 6 cm) closes with
    ``p.close_force`` (~33 N) and one beyond it — only the extended search plans those — with
    ``p.lever_force`` (255: the 3F's 60 N, about twice the torque).

    :param g: the candidate about to close (its ``lever``, m: 0 for cuboids).
    :param p: the skill's parameters (`twin.skill.skill.SkillParams`).
    :returns: the force request for the close.
    """
    return int(p.lever_force) if g.lever > p.grasp.max_lever + 1e-9 else int(p.close_force)

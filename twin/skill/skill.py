"""The removal skill, written once against the action interface (`Arm`, `Gripper`).

1. **Rank** the object's pinch candidates from what the robot knows — its estimated box, the
   other boxes and, when given, the point cloud (`twin.skill.grasp_rank.rank_grasps`): fingers may
   shove neighbours that yield, a candidate retreats to a shallower pinch where a finger would
   land on something, covered objects have none.
2. **Push or tip** when none is feasible (``push`` / ``tip`` params set; `twin.skill.rearrange`): a
   short straight shove of a neighbour or of the object with closed fingers, the one after which
   the object's best grasp is cheapest (`twin.skill.push`); when no push helps, a leaning or
   edge-standing box (the object or a neighbour) is tipped onto a stable face by a push above its
   centre of mass (`twin.skill.tip`). Then the boxes are observed again (``reobserve``; else
   dead-reckoned) and the candidates re-ranked. Still nothing: the **extended search**
   (``extended_search``; `twin.skill.extended_search`: longer levers, steeper approaches, longer
   shoves); nothing there either: an *exploring* push of the object, ranked again after it.
   Nothing feasible after that: ``infeasible``. ``SkillResult.search`` says which search
   gave the candidates.
3. **Predict** (``predictor`` given): the best few candidates are tried on a copy of the world
   and ordered by the predicted outcome (success first, then least disturbance); the skill
   then executes in that order (`twin.skill.predict`).
4. **Try** the candidates in order (`twin.skill.pick.try_pick`), at most ``max_attempts`` that reach
   the object: a descent stopped by contact backs out and moves on to the next candidate, an
   unreachable pre-grasp is skipped (when every candidate is out of reach, room is made as in
   step 2 and the object planned again, once), a grasp that slips in the first centimetres of the lift is
   set down where it was (`twin.skill.slip`) and the object re-planned (observed again, the
   candidates like the slipped one left out); anything else ends the removal with its reason.
5. **Carry** the held object to the bin and release it (`twin.skill.pick.carry_to_bin`).

The same function runs on `SimArm`/`SimGripper` and on `URArm`/`Robotiq3F`; everything it
tried is in the `SkillResult`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import count
from typing import Any

import numpy as np

from twin.errors import UsageError
from twin.geometry.box import Box
from twin.geometry.transforms import T_to_pose, rotvec_to_matrix
from twin.robot.interface import DEFAULT_CONTACT_FORCE, Arm, Gripper, GripperMode
from twin.robot.sim_gripper import pinch_gap_to_position
from twin.skill.extended_search import extended_search
from twin.skill.grasp import Grasp, GraspParams, top_z
from twin.skill.grasp_rank import RankWeights, rank_grasps
from twin.skill.pick import BLOCKED, PICKED, SKIPPED, SLIPPED, carry_to_bin, try_pick
from twin.skill.push import PushParams
from twin.skill.rearrange import explore, make_room
from twin.skill.slip import SlipParams
from twin.skill.tip import TipParams

MAX_SKIPPED = 8  # unreachable candidates passed over before the removal gives up
PILE_RADIUS = 0.5  # m; objects this close (horizontally) count for the transit height


@dataclass(frozen=True)
class SkillParams:
    approach: float = 0.10  # m back along the approach for the pre-grasp
    lift: float = 0.20  # m straight up after closing
    speed: float = 0.25  # m/s (UR default)
    accel: float = 1.2  # m/s^2 (UR default)
    approach_speed: float = 0.10  # m/s for the guarded descent and the first lift
    contact_force: float = DEFAULT_CONTACT_FORCE  # N that stops the descent
    clearance_z: float = 0.03  # m, finger tips (and a lifted object) above the pile during transits
    max_attempts: int = 3  # candidates that may reach the object in one removal
    close_speed: int = 128  # 0..255
    close_force: int = 100  # 0..255 (~33 N)
    lever_force: int = 255  # 0..255 (~60 N), for a pinch beyond the default lever limit (twin.skill.pick.grip_force)
    open_position: int = 0  # fully open, for the release
    gap_to_position: Callable[[float], int] = pinch_gap_to_position  # pad gap (m) -> request 0..255
    rise_tol: float = 0.02  # m; the object must follow the TCP's lift within this
    drop_pose: tuple[float, ...] = (0.08, -0.60, 0.05, np.pi, 0.0, 0.0)  # TCP over the bin
    grasp: GraspParams = field(default_factory=GraspParams)
    weights: RankWeights = field(default_factory=RankWeights)
    push: PushParams | None = field(default_factory=PushParams)  # None: never push
    tip: TipParams | None = field(default_factory=TipParams)  # None: never tip a leaning box
    slip: SlipParams | None = field(default_factory=SlipParams)  # None: lift without watching for a slip
    extended_search: bool = True  # a second grasp search when the default finds nothing (twin.skill.extended_search)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.contact_force) and self.contact_force > 0):
            raise UsageError(f"contact force must be > 0 N, got {self.contact_force!r}")
        for name in ("close_force", "lever_force"):
            if not 0 <= getattr(self, name) <= 255:
                raise UsageError(f"{name} is a gripper force request in 0..255, got {getattr(self, name)!r}")
        if self.max_attempts < 1:
            raise UsageError(f"max_attempts must be at least 1, got {self.max_attempts}")

    @property
    def extended(self) -> GraspParams | None:
        """The extended search's parameters (from ``grasp``), or None when ``extended_search`` is off."""
        return extended_search(self.grasp) if self.extended_search else None


@dataclass
class SkillResult:
    success: bool
    reason: str = ""  # "", infeasible, unreachable, descent_blocked, held_up, grasp_missed, dropped, collision
    message: str = ""
    grasp: Grasp | None = None  # the candidate that was executed last
    tcp_waypoints: list[np.ndarray] = field(default_factory=list)
    attempts: list[dict[str, Any]] = field(default_factory=list)  # per candidate tried: rank, status, reason
    candidates: int = 0  # feasible candidates after ranking
    push: dict[str, Any] | None = None  # the push or tip executed, if any (``kind``)
    prediction: dict[str, Any] | None = None  # what the predictor said (twin.skill.predict)
    search: str = "default"  # which grasp search gave the candidates: default or extended (twin.skill.extended_search)


Predictor = Callable[[list[Grasp], Box, list[Box]], tuple[list[Grasp], dict[str, Any]]]
Reobserve = Callable[[], tuple[Box, list[Box]]]


def tcp_yaw(pose: np.ndarray) -> float:
    R = rotvec_to_matrix(pose[3:])
    return float(np.arctan2(R[1, 0], R[0, 0]))


def remove_object(arm: Arm, gripper: Gripper, box: Box, others: list[Box], params: SkillParams | None = None,
                  track: Callable[[], np.ndarray] | None = None, on_phase: Callable[[str], None] | None = None,
                  cloud: np.ndarray | None = None, predictor: Predictor | None = None,
                  reobserve: Reobserve | None = None, candidates: list[Grasp] | None = None) -> SkillResult:
    """Pick ``box`` out of the pile and drop it in the bin (see the module docstring).
    ``candidates`` (ranked, feasible) replaces step 1: the skill tries exactly those."""
    p = params or SkillParams()

    def phase(name: str) -> None:
        if on_phase is not None:
            on_phase(name)

    def plan(b: Box, o: list[Box], params: GraspParams) -> list[Grasp]:
        return rank_grasps(b, o, params, tcp_yaw(arm.actual_tcp_pose()), cloud, p.weights)

    wide = p.extended  # the extended search's parameters (None: off)

    def extend(b: Box, o: list[Box], ranked: list[Grasp]) -> tuple[list[Grasp], GraspParams, str]:
        """``ranked`` (the default search's) when it has a feasible candidate or there is no extended
        search; else the extended search's ranking when that has one."""
        if not any(g.feasible for g in ranked) and wide is not None:
            ext = plan(b, o, wide)
            if any(g.feasible for g in ext):
                return ext, wide, "extended"
        return ranked, p.grasp, "default"

    ranked = list(candidates) if candidates is not None else plan(box, others, p.grasp)
    result = SkillResult(False)
    if not any(g.feasible for g in ranked) and (p.push is not None or p.tip is not None):
        _ready(gripper)  # a push or tip that opens a default grasp comes first
        room = make_room(arm, gripper, box, others, p, phase, reobserve, explore_last=False)
        result.push = room.record
        if room.failed:
            return _failed(result, "push_failed", room.failed)
        if room.record is not None:
            box, others = room.box, room.others
            ranked = plan(box, others, p.grasp)
    # gp: the search in use (the default; the extended one where the default found nothing)
    ranked, gp, result.search = extend(box, others, ranked)
    if not any(g.feasible for g in ranked) and result.push is None and p.push is not None:
        room = explore(arm, gripper, box, others, p, phase, reobserve)  # the last move: an exploring push
        result.push = room.record
        if room.failed:
            return _failed(result, "push_failed", room.failed)
        if room.record is not None:
            box, others = room.box, room.others
            ranked, gp, result.search = extend(box, others, plan(box, others, p.grasp))
    feasible = [g for g in ranked if g.feasible]
    result.candidates = len(feasible)
    if not feasible:
        why = ranked[0].reason if ranked else "too_wide"
        pushed = f" after a {result.push.get('kind', 'push')}" if result.push else ""
        return _failed(result, "infeasible", f"no pinch grasp{pushed}: {why}")
    if predictor is not None:
        feasible, result.prediction = predictor(feasible, box, others)
    _ready(gripper)
    pile_top = max((top_z(o) for o in others if np.linalg.norm(np.asarray(o.pos)[:2] - box.pos[:2]) < PILE_RADIUS),
                   default=p.grasp.table_z)
    bottom = float(box.pos[2]) - (top_z(box) - float(box.pos[2]))  # the object's lowest point
    skipped = reached = 0
    queue, slipped = list(feasible), []
    for rank in count():  # bounded: every pass pops the queue; it refills after a slip (max_attempts) or once
        if not queue or reached >= p.max_attempts or skipped >= MAX_SKIPPED:
            if reached or result.push is not None or candidates is not None or (p.push is None and p.tip is None):
                break
            # every candidate was beyond the arm's reach: make room (push or tip) and plan again, once
            room = make_room(arm, gripper, box, others, p, phase, reobserve)
            result.push = room.record
            if room.failed:
                return _failed(result, "push_failed", room.failed)
            if room.record is None:
                break
            box, others = room.box, room.others
            queue = [c for c in plan(box, others, gp) if c.feasible]
            skipped = 0
            continue
        g = queue.pop(0)
        result.grasp = g
        attempt = try_pick(arm, gripper, g, p, track, phase, pile_top, bottom)
        status, reason, message = attempt.status, attempt.reason, attempt.message
        result.attempts.append({"rank": rank, "status": status, "reason": reason, "message": message,
                                "pose": g.pose(), "depth_m": g.depth,
                                "tilt_deg": float(np.degrees(g.tilt)), "pushes": dict(g.pushes),
                                "search": result.search})
        if status == SKIPPED:
            skipped += 1
            continue
        reached += 1
        if status == BLOCKED:
            continue
        if status == SLIPPED:  # set down where it was: look again and re-plan without that grasp
            slipped.append(g)
            box, others = reobserve() if reobserve is not None else (box, others)
            queue = [c for c in plan(box, others, gp) if c.feasible and not any(_alike(c, o) for o in slipped)]
            continue
        if status != PICKED:
            return _failed(result, reason, message)
        pre = g.T_base_tcp.copy()
        pre[:3, 3] -= p.approach * g.approach
        result.tcp_waypoints = [T_to_pose(pre), T_to_pose(g.T_base_tcp)]
        reason, message = carry_to_bin(arm, gripper, p, phase, put_back=attempt.lift_from)
        if reason:
            return _failed(result, reason, message)
        result.success = True
        return result
    last = result.attempts[-1] if result.attempts else {"reason": "unreachable"}
    return _failed(result, str(last["reason"]), f"{len(result.attempts)} candidates tried, none held")


def _alike(a: Grasp, b: Grasp, near: float = 0.02, angle: float = np.radians(20.0)) -> bool:
    """Two candidates that pinch the same place the same way (within ``near`` m and ``angle``)."""
    return bool(np.linalg.norm(a.T_base_tcp[:3, 3] - b.T_base_tcp[:3, 3]) < near
                and abs(float(a.T_base_tcp[:3, 0] @ b.T_base_tcp[:3, 0])) > np.cos(angle))


def _ready(gripper: Gripper) -> None:
    status = gripper.status()
    if not status.ready:
        gripper.activate()
    if gripper.status().mode != GripperMode.PINCH:
        gripper.set_mode(GripperMode.PINCH)


def _failed(result: SkillResult, reason: str, message: str) -> SkillResult:
    result.success, result.reason, result.message = False, reason, message
    return result

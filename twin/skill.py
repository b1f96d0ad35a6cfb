"""The removal skill, written once against the action interface (`Arm`, `Gripper`).

Sequence (all poses ``[x, y, z, rx, ry, rz]`` in the base frame):

1. plan a top-down pinch from the object's estimated box (`twin.grasp.plan_grasp`), checking
   the finger volumes against the other boxes — ``infeasible`` without any motion if none fits;
2. open the pinch to the object's width plus a margin per side (not wider: the fingers must fit
   into the gaps between neighbours), rise to the pre-grasp height if below it, ``move_l`` across
   to the pre-grasp ``approach`` above the object, descend;
3. close with ``force``; the gripper's own object detection must report contact (else
   ``grasp_missed``);
4. lift ``lift`` straight up (halved down to 5 cm when out of reach, e.g. the top of a tall
   stack); the object must still be held (gripper status, and the optional
   ``track`` callable — ground truth in the twin — must see it rise with the TCP, else
   ``dropped``);
5. carry over the bin, open, and return to the pre-grasp height above the bin.

Transits (to the pre-grasp, over the bin) fall back to ``move_j_pose`` — UR's movej with a pose
target — when the arm offers it and the straight line cannot be followed.

A motion that fails returns ``unreachable`` / ``collision`` with the arm's message. The same
function runs on `SimArm`/`SimGripper` and on `URArm`/`Robotiq3F`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from twin.grasp import Grasp, GraspParams, plan_grasp
from twin.interface import Arm, Box, Gripper, GripperMode, MotionFailure, MotionResult
from twin.sim_gripper import pinch_gap_to_position
from twin.transforms import T_to_pose

MIN_LIFT = 0.05  # m; the shortest lift tried when the full one is out of reach
CARRY_MAX_Z = 0.35  # m (base frame); the bin is not reachable higher up (0.65 m above the table)


@dataclass(frozen=True)
class SkillParams:
    approach: float = 0.10  # m above the grasp for the pre-grasp
    lift: float = 0.20  # m straight up after closing
    speed: float = 0.25  # m/s (UR default)
    accel: float = 1.2  # m/s^2 (UR default)
    approach_speed: float = 0.10  # m/s for the last descent and the first lift
    close_speed: int = 128  # 0..255
    close_force: int = 100  # 0..255 (~33 N)
    open_position: int = 0  # fully open, for the release
    gap_to_position: Callable[[float], int] = pinch_gap_to_position  # pad gap (m) -> request 0..255
    rise_tol: float = 0.02  # m; the object must follow the TCP's lift within this
    drop_pose: tuple[float, ...] = (0.08, -0.60, 0.05, np.pi, 0.0, 0.0)  # TCP over the bin
    grasp: GraspParams = field(default_factory=GraspParams)


@dataclass
class SkillResult:
    success: bool
    reason: str = ""  # "", infeasible, unreachable, grasp_missed, dropped, collision
    message: str = ""
    grasp: Grasp | None = None
    tcp_waypoints: list[np.ndarray] = field(default_factory=list)


def _fail_reason(res: MotionResult) -> str:
    if res.failure in (MotionFailure.COLLISION, MotionFailure.PROTECTIVE_STOP):
        return "collision"
    return "unreachable"


def remove_object(arm: Arm, gripper: Gripper, box: Box, others: list[Box], params: SkillParams | None = None,
                  track: Callable[[], np.ndarray] | None = None,
                  on_phase: Callable[[str], None] | None = None) -> SkillResult:
    """Pick ``box`` out of the pile and drop it in the bin (see the module docstring)."""
    p = params or SkillParams()
    tcp_now = arm.actual_tcp_pose()
    grasp, why = plan_grasp(box, others, p.grasp, ref_yaw=_tcp_yaw(tcp_now))
    if grasp is None:
        return SkillResult(False, "infeasible", f"no pinch grasp: {why}")
    result = SkillResult(False, grasp=grasp)
    T = grasp.T_base_tcp
    pre = T.copy()
    pre[2, 3] += p.approach
    lifted = T.copy()
    lifted[2, 3] += p.lift
    result.tcp_waypoints = [T_to_pose(x) for x in (pre, T, lifted)]

    def phase(name: str) -> None:
        if on_phase is not None:
            on_phase(name)

    def move(T_target: np.ndarray, speed: float) -> MotionResult:
        return arm.move_l(T_to_pose(T_target), speed, p.accel)

    status = gripper.status()
    if not status.ready:
        gripper.activate()
    if status.mode != GripperMode.PINCH:
        gripper.set_mode(GripperMode.PINCH)
    phase("approach")
    pre_open = p.gap_to_position(grasp.open_gap)
    gripper.move(pre_open, 255, p.close_force, wait=False)
    now = np.asarray(arm.actual_tcp_pose(), float)
    res = MotionResult.success(0.0)
    if now[2] < pre[2, 3] - 1e-3:  # rise first: a straight line up-and-over could sweep the pile
        res = arm.move_l([now[0], now[1], pre[2, 3], *now[3:]], p.speed, p.accel)
    if res.ok:
        res = move(pre, p.speed)
    transit = getattr(arm, "move_j_pose", None)  # UR's movej to a pose, where the arm offers it
    if not res.ok and res.failure == MotionFailure.UNREACHABLE and transit is not None:
        res = transit(T_to_pose(pre))  # a line that cannot be followed (e.g. near the elbow singularity)
    if not res.ok:
        return _failed(result, _fail_reason(res), res.message)
    gripper.move(pre_open, 255, p.close_force, wait=True)
    phase("descend")
    res = move(T, p.approach_speed)
    if not res.ok:
        move(pre, p.approach_speed)
        return _failed(result, _fail_reason(res), res.message)
    phase("close")
    st = gripper.move(255, p.close_speed, p.close_force, wait=True)
    if not st.object_held:
        gripper.move(p.open_position, 255, p.close_force, wait=True)
        move(pre, p.approach_speed)
        return _failed(result, "grasp_missed", f"gripper reports no object (detection {st.detection})")
    z0 = track()[2] if track is not None else None
    phase("lift")
    lift = p.lift
    res = move(lifted, p.approach_speed)
    while not res.ok and res.failure == MotionFailure.UNREACHABLE and lift > MIN_LIFT:
        lift = max(lift / 2, MIN_LIFT)  # near the top of the reach (a tall stack): lift less
        lifted = T.copy()
        lifted[2, 3] += lift
        res = move(lifted, p.approach_speed)
    if not res.ok:
        return _failed(result, _fail_reason(res), res.message)
    result.tcp_waypoints[2] = T_to_pose(lifted)
    st = gripper.status()
    if not st.object_held:
        return _failed(result, "dropped", "gripper lost the object during the lift")
    if track is not None and z0 is not None:
        rise = track()[2] - z0
        if rise < lift - p.rise_tol:
            return _failed(result, "dropped", f"object rose {rise * 100:.1f} cm of the TCP's {lift * 100:.0f} cm")
    phase("carry")
    drop = np.array(p.drop_pose, float)
    above_drop = drop.copy()
    above_drop[2] = max(drop[2], min(lifted[2, 3], CARRY_MAX_Z))
    transit = getattr(arm, "move_j_pose", None)
    res = arm.move_l(above_drop, p.speed, p.accel)
    if not res.ok and res.failure == MotionFailure.UNREACHABLE and transit is not None:
        res = transit(above_drop)
    if not res.ok:
        return _failed(result, _fail_reason(res), res.message)
    res = arm.move_l(drop, p.speed, p.accel)
    if not res.ok:
        return _failed(result, _fail_reason(res), res.message)
    phase("release")
    gripper.move(p.open_position, 255, p.close_force, wait=True)
    phase("retreat")
    arm.move_l(above_drop, p.speed, p.accel)
    result.success = True
    return result


def _failed(result: SkillResult, reason: str, message: str) -> SkillResult:
    result.success, result.reason, result.message = False, reason, message
    return result


def _tcp_yaw(pose: np.ndarray) -> float:
    from twin.transforms import rotvec_to_matrix

    R = rotvec_to_matrix(pose[3:])
    return float(np.arctan2(R[1, 0], R[0, 0]))

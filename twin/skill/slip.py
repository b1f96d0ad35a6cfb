"""The first centimetres of a lift, watched for a slip; a slipping grasp is set down, not dropped.

After the pinch closes on the object the arm lifts only ``probe`` m, slowly (``speed``), and
compares before and after (written against the action interface, so it runs on the real cell):

* **finger contact** — the gripper must still report the object (gDTx) and its fingers must not
  have closed further than ``finger_tol`` counts of 0–255: fingers that close on while the arm
  lifts are losing the object (it turns or slides out from between the pads);
* **object motion** (when ``track`` is given: the object's position, ground truth in the twin,
  a tracker on a real cell) — the object's offset from the TCP, d = p_obj − p_tcp (base frame),
  may change by at most ``object_tol``: an object that swings about the pinch or stays behind
  moves relative to the fingers.

A slip ends the try with the arm lowering the object back to where the lift began
(`set_down`), opening and backing out along the approach to the pre-grasp: the pile gets the
object back where it was instead of having it dropped from the carry height, and the skill
re-plans (`twin.skill.skill.remove_object`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from twin.errors import UsageError
from twin.robot.interface import Arm, Gripper, MotionResult


@dataclass(frozen=True)
class SlipParams:
    probe: float = 0.02  # m of lift watched
    speed: float = 0.03  # m/s during the probe
    finger_tol: int = 4  # counts (0–255) the fingers may close on during the probe
    object_tol: float = 0.005  # m the object may move relative to the TCP during the probe

    def __post_init__(self) -> None:
        if not 0.0 < self.probe <= 0.05:
            raise UsageError(f"slip probe must be in (0, 0.05] m, got {self.probe!r}")
        if not (self.speed > 0 and self.object_tol > 0 and self.finger_tol >= 0):
            raise UsageError("slip probe speed and object tolerance must be > 0, finger tolerance >= 0")


@dataclass
class SlipCheck:
    """What the probe saw: ``slipped`` and why (``message``), the motion ``res`` of the probe
    lift, and the measurements (finger closure in counts, object shift in m)."""

    slipped: bool
    message: str = ""
    res: MotionResult = field(default_factory=lambda: MotionResult.success(0.0))
    measured: dict[str, Any] = field(default_factory=dict)


def probe_lift(arm: Arm, gripper: Gripper, p: SlipParams, accel: float,
               track: Callable[[], np.ndarray] | None = None) -> SlipCheck:
    """Lift ``p.probe`` m straight up and judge the grasp (module docstring)."""
    st0 = gripper.status()
    f0 = np.array(st0.position[:3], float)
    tcp0 = np.asarray(arm.actual_tcp_pose(), float)
    d0 = track() - tcp0[:3] if track is not None else None
    res = arm.move_l([*tcp0[:2], tcp0[2] + p.probe, *tcp0[3:]], p.speed, accel)
    if not res.ok:
        return SlipCheck(False, res=res)  # not a slip: the caller's lift handles a refused motion
    st1 = gripper.status()
    closed = float(np.max(np.array(st1.position[:3], float) - f0))
    measured: dict[str, Any] = {"fingers_closed_counts": round(closed, 1)}
    why = ""
    if not st1.object_held:
        why = "the gripper lost contact"
    elif closed > p.finger_tol:
        why = f"the fingers closed {closed:.0f} counts further"
    if d0 is not None and track is not None:
        shift = float(np.linalg.norm(track() - np.asarray(arm.actual_tcp_pose(), float)[:3] - d0))
        measured["object_shift_m"] = round(shift, 4)
        if not why and shift > p.object_tol:
            why = f"the object moved {shift * 1000:.0f} mm against the fingers"
    return SlipCheck(bool(why), f"slipped in the first {p.probe * 100:.0f} cm of the lift: {why}" if why else "",
                     res, measured)


def set_down(arm: Arm, gripper: Gripper, lift_from: np.ndarray, pre: np.ndarray, speed: float, accel: float,
             open_position: int, force: int) -> MotionResult:
    """Lower back to ``lift_from`` (the TCP pose the lift began at, UR pose), open the pinch and
    back out to ``pre`` (the pre-grasp, UR pose); the result of the way down."""
    down = arm.move_l(lift_from, speed, accel)
    gripper.move(open_position, 255, force, wait=True)
    arm.move_l(pre, speed, accel)
    return down

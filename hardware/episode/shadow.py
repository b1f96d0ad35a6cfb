"""The twin's prediction of what the hardware does, and the tracking error between the two.

`PredictedArm` / `PredictedGripper` sit between the removal skill and the hardware drivers. Each
command goes first to the run process's own twin (a `twin.skill.rig.Rig` of the same scenario and
seed — or an empty cell), which executes it in simulation (fast, not paced), then to the
hardware. What the skill gets back is always the hardware's answer.

Tracking (per arm motion): the twin's joints ``q̂(τ)`` are sampled every physics step during
the simulated motion, ``τ`` = sim seconds since the motion started; the measured joints
``q(t)`` are sampled from RTDE at ``sample_hz`` during the real motion, ``t`` = wall seconds
since the command was sent, scaled by ``time_scale`` (the emulator's real-time factor; 1 on a
real robot) to ``τ``. The command latency (controller planning, transport) is removed: the
measured onset (first sample ``ONSET_RAD`` from the start) is aligned with the predicted one,
and reported as ``onset_lag``. The error at each measured sample is ``e = q(τ) − q̂(τ − lag)``
(``q̂`` linearly interpolated, held at its ends); the report gives the joint RMS
``sqrt(mean(e²))`` (rad) over all samples and joints, and the TCP position error
``‖FK(q)·T_flange_tcp − FK(q̂)·T_flange_tcp‖`` (mm, DH kinematics) as RMS and max. Gripper:
after every blocking gripper command, the real and the twin's object detection
(`GripperStatus.object_held`) are compared; each difference is a disagreement.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from twin.geometry.box import Box
from twin.robot.interface import FloatArray, GripperMode, GripperStatus, MotionResult, check_contact_force
from twin.robot.ur_kinematics import fk_dh
from twin.skill.rig import Rig

ONSET_RAD = 1e-3  # rad of joint travel that marks the start of a motion


@dataclass
class MotionTrace:
    kind: str
    t0_sim: float  # twin sim time at the motion's start (the episode timeline)
    pred_t: FloatArray
    pred_q: FloatArray
    meas_t: FloatArray
    meas_q: FloatArray
    ok_real: bool
    ok_twin: bool

    @property
    def latency_s(self) -> float:
        """Onset lag of the measured motion behind the predicted one (s, ``τ`` units): first
        time the joints are ``ONSET_RAD`` away from their start, measured minus predicted."""
        def onset(t: FloatArray, q: FloatArray) -> float | None:
            if len(q) == 0:
                return None
            moved = np.flatnonzero(np.max(np.abs(q - q[0]), axis=1) > ONSET_RAD)
            return float(t[moved[0]]) if len(moved) else None
        a, b = onset(self.meas_t, self.meas_q), onset(self.pred_t, self.pred_q)
        return max(a - b, 0.0) if a is not None and b is not None else 0.0

    def errors(self) -> FloatArray:
        """(N, 6) joint errors at the measured samples (rad), onset lag removed."""
        if len(self.meas_t) == 0 or len(self.pred_t) == 0:
            return np.zeros((0, 6))
        return self.meas_q - self.predicted_at(self.meas_t)

    def predicted_at(self, t: FloatArray) -> FloatArray:
        """The twin's joints at measured times ``t`` (the onset lag removed)."""
        t = np.asarray(t) - self.latency_s
        return np.stack([np.interp(t, self.pred_t, self.pred_q[:, j]) for j in range(6)], axis=1)


@dataclass
class Tracking:
    T_flange_tcp: FloatArray
    traces: list[MotionTrace] = field(default_factory=list)
    gripper: list[dict[str, Any]] = field(default_factory=list)

    def report(self) -> dict[str, Any]:
        errs = [tr.errors() for tr in self.traces]
        e = np.concatenate(errs) if errs else np.zeros((0, 6))
        tcp = []
        for tr in self.traces:
            if len(tr.meas_t) and len(tr.pred_t):
                pred = tr.predicted_at(tr.meas_t)
                for qm, qp in zip(tr.meas_q, pred, strict=True):
                    tcp.append(np.linalg.norm((fk_dh(qm) @ self.T_flange_tcp)[:3, 3]
                                              - (fk_dh(qp) @ self.T_flange_tcp)[:3, 3]))
        t = np.array(tcp) * 1000.0
        disagree = [g for g in self.gripper if g["real_held"] != g["twin_held"]]
        return {
            "motions": len(self.traces), "samples": int(e.shape[0]),
            "joint_rms_rad": float(np.sqrt(np.mean(e**2))) if e.size else None,
            "joint_max_rad": float(np.max(np.abs(e))) if e.size else None,
            "tcp_rms_mm": float(np.sqrt(np.mean(t**2))) if t.size else None,
            "tcp_max_mm": float(np.max(t)) if t.size else None,
            "onset_lag_mean_s": float(np.mean([tr.latency_s for tr in self.traces])) if self.traces else None,
            "outcome_disagreements": sum(tr.ok_real != tr.ok_twin for tr in self.traces),
            "gripper_checks": len(self.gripper), "gripper_disagreements": disagree,
        }


class PredictedArm:
    """`twin.robot.interface.Arm`: the twin predicts, then the hardware arm moves (its result returned)."""

    def __init__(self, real: Any, twin: Rig, tracking: Tracking, time_scale: float = 1.0,
                 sample_hz: float = 100.0, on_motion: Callable[[MotionTrace], None] | None = None) -> None:
        self.real, self.twin, self.tracking = real, twin, tracking
        self.time_scale, self.sample_hz, self.on_motion = time_scale, sample_hz, on_motion
        self._samples: list[tuple[float, FloatArray]] = []
        self._force = 15.0
        twin.scene.controllers.append(self._sample_twin)
        self._recording = False

    def _sample_twin(self, t: float) -> None:
        if self._recording:
            self._samples.append((t, self.twin.arm.actual_q()))

    @property
    def ignore(self) -> set[str]:
        """Objects the planners do not avoid (the one being picked), as `SimArm.ignore`: the
        hardware arm's and the twin's alike."""
        return self.twin.arm.ignore

    @ignore.setter
    def ignore(self, names: set[str]) -> None:
        self.twin.arm.ignore = set(names)
        self.real.ignore = set(names)

    @property
    def obstacle_boxes(self) -> list[Box] | None:
        """The boxes both planners plan around — the hardware arm's and the twin's, so that the
        twin predicts the motion the arm makes (the policy's view of the pile, never the twin's
        own simulated poses)."""
        return self.twin.arm.obstacle_boxes  # type: ignore[no-any-return]

    @obstacle_boxes.setter
    def obstacle_boxes(self, boxes: list[Box] | None) -> None:
        self.real.obstacle_boxes = boxes  # first: the real planner refuses a set it cannot take
        self.twin.arm.obstacle_boxes = None if boxes is None else list(boxes)

    def after_removal(self, name: str, success: bool, settle_s: float) -> None:
        """The twin's side of a finished pick, as `twin.skill.removal.remove_physical`: a picked object
        leaves the cell, the pile settles."""
        from twin.skill.removal import KEEP_AWAKE_S

        scene = self.twin.scene
        if success and name in scene.present:
            scene.delete(name)
        scene.settle(max_time=settle_s, keep_awake_s=KEEP_AWAKE_S)

    def _predict(self, kind: str, target: FloatArray, speed: float,
                 accel: float) -> tuple[MotionResult, FloatArray, FloatArray]:
        arm = self.twin.arm
        t0 = self.twin.scene.time
        self._samples = [(t0, arm.actual_q())]
        self._recording = True
        try:
            res = self._command(arm, kind)(target, speed, accel)
        except Exception:  # a refused prediction is reported by the hardware side as well
            res = MotionResult(False)
        finally:
            self._recording = False
        ts = np.array([s[0] for s in self._samples]) - t0
        return res, ts, np.array([s[1] for s in self._samples])

    def _measure(self, run: Callable[[], MotionResult]) -> tuple[MotionResult, FloatArray, FloatArray]:
        if getattr(self.real, "dry_run", False):
            res = run()
            q = self.real.actual_q()
            return res, np.array([res.duration_s * self.time_scale]), q[None]
        samples: list[tuple[float, FloatArray]] = []
        done = threading.Event()
        t0 = time.perf_counter()

        def sample() -> None:
            period = 1.0 / self.sample_hz
            while not done.is_set():
                try:
                    samples.append((time.perf_counter() - t0, self.real.actual_q()))
                except Exception:  # link lost: the motion reports it
                    return
                done.wait(period)

        thread = threading.Thread(target=sample, daemon=True)
        thread.start()
        try:
            res = run()
        finally:
            done.set()
            thread.join(timeout=1.0)
        ts = np.array([s[0] for s in samples]) * self.time_scale
        return res, ts, np.array([s[1] for s in samples]).reshape(-1, 6)

    def _command(self, arm: Any, kind: str) -> Callable[..., MotionResult]:
        if kind == "move_until_contact":
            return lambda p, v, a: arm.move_until_contact(p, v, a, self._force)
        return arm.move_j if kind == "move_j" else arm.move_l

    def _move(self, kind: str, target: FloatArray | list[float], speed: float, accel: float) -> MotionResult:
        target = np.asarray(target, float)
        t0_sim = self.twin.scene.time
        send = self._command(self.real, kind)
        # the envelope check runs first: a refused command is neither predicted nor sent
        check = getattr(self.real, "envelope", None)
        if check is not None and kind != "move_j":
            check.check_move_l(target, speed, accel)
        pred, pt, pq = self._predict(kind, target, speed, accel)
        res, mt, mq = self._measure(lambda: send(target, speed, accel))
        trace = MotionTrace(kind, t0_sim, pt, pq, mt, mq, res.ok, pred.ok)
        self.tracking.traces.append(trace)
        if self.on_motion is not None:
            self.on_motion(trace)
        return res

    def move_j(self, q: FloatArray | list[float], speed: float = 1.05, accel: float = 1.4) -> MotionResult:
        return self._move("move_j", q, speed, accel)

    def move_l(self, pose: FloatArray | list[float], speed: float = 0.25, accel: float = 1.2) -> MotionResult:
        return self._move("move_l", pose, speed, accel)

    def move_until_contact(self, pose: FloatArray | list[float], speed: float = 0.25, accel: float = 1.2,
                           force: float = 15.0) -> MotionResult:
        check_contact_force(force)
        self._force = force
        return self._move("move_until_contact", pose, speed, accel)

    def stop(self) -> None:
        self.real.stop()

    def actual_q(self) -> FloatArray:
        return np.asarray(self.real.actual_q())

    def actual_tcp_pose(self) -> FloatArray:
        return np.asarray(self.real.actual_tcp_pose())


class PredictedGripper:
    """`twin.robot.interface.Gripper`: the twin's gripper predicts, the hardware's status is returned."""

    def __init__(self, real: Any, twin: Rig, tracking: Tracking,
                 on_status: Callable[[str, GripperStatus, GripperStatus], None] | None = None) -> None:
        self.real, self.twin, self.tracking, self.on_status = real, twin, tracking, on_status

    def _compare(self, what: str, real: GripperStatus) -> GripperStatus:
        twin = self.twin.gripper.status()
        self.tracking.gripper.append({"command": what, "sim_time": self.twin.scene.time,
                                      "real_held": real.object_held, "twin_held": twin.object_held,
                                      "real_position": real.position[0], "twin_position": twin.position[0]})
        if self.on_status is not None:
            self.on_status(what, real, twin)
        return real

    def activate(self, timeout_s: float = 5.0) -> GripperStatus:
        self.twin.gripper.activate(timeout_s)
        return self._compare("activate", self.real.activate(timeout_s))

    def set_mode(self, mode: GripperMode | str, timeout_s: float = 5.0) -> GripperStatus:
        self.twin.gripper.set_mode(mode, timeout_s)
        return self._compare("set_mode", self.real.set_mode(mode, timeout_s))

    def move(self, position: int, speed: int = 255, force: int = 150, wait: bool = True,
             timeout_s: float = 5.0) -> GripperStatus:
        self.twin.gripper.move(position, speed, force, wait, timeout_s)
        st = self.real.move(position, speed, force, wait, timeout_s)
        return self._compare(f"move {position}", st) if wait else st

    def status(self) -> GripperStatus:
        return self.real.status()

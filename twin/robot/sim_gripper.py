"""`SimGripper`: the Robotiq 3F of the twin, driven like the real one (0–255 requests).

The model (``assets/robotiq_3f/robotiq_3f.xml``) has one closing servo ``close`` whose control is
the position request itself (0 = open … 255 = closed; joint_1 = 0.0495 + ctrl · 0.5936 / 255 rad,
the pinch stroke) and a scissor servo ``scissor`` whose control is the scissor angle (rad).

Each physics step the scene calls `SimGripper.update` with the sim time ``t``; it moves a ramp
``r`` towards the request ``R`` at the requested finger speed and writes ``ctrl[close] = r``:

    v_pad = 0.022 + 0.088 · speed / 255            (m/s, speed of one pad)
    dr/dt = v_pad · 255 / ((PINCH_GAP_OPEN_M - PINCH_GAP_CLOSED_M) / 2)   (units/s)

The grip force limit is enforced by saturating the servo: the pads' normal force F (finger A
against B + C) maps to the summed joint_1 torque through virtual work,

    F = 15 + 45 · force / 255 N,   |tau| <= 2 · F · dx_pad/dq1,

with dx_pad/dq1 the pad's closing-direction speed per unit joint_1 speed along the coupled
finger motion (from ``mj_jac``). A finger that stalls (|dq| small) before its request is reported
as stopped by contact (gDTx 2 closing, 1 opening); one within `AT_TOLERANCE` as at request (3).

Activation takes `ACTIVATION_S` and a mode change `MODE_CHANGE_S` of sim time (gIMC 1 / 2);
a mode change opens the fingers and turns the scissor axis to `SCISSOR_ANGLE[mode]`. In scissor
mode the position request drives the scissor axis (0 = -0.178 rad … 255 = +0.192 rad) and the
fingers stay open. Fingers B and C follow A rigidly (one closing input), so gDTA = gDTB = gDTC.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from twin.errors import UsageError
from twin.robot.interface import (
    GripperCommand,
    GripperMode,
    GripperStatus,
    MotionRejected,
    MotionStatus,
    ObjectDetection,
    check_timeout,
    check_wait,
    parse_mode,
)

# Pinch-mode pad gap (m, face to face along the tcp x axis) vs position request, measured on the
# model with the coupled joints at their commanded values (see assets/robotiq_3f/README.md).
PINCH_GAP_TABLE: tuple[tuple[int, float], ...] = (
    (0, 0.12474), (15, 0.11775), (30, 0.11068), (45, 0.10354), (60, 0.09634), (75, 0.08909),
    (90, 0.08181), (105, 0.07450), (120, 0.06718), (135, 0.05986), (150, 0.05254),
    (165, 0.04525), (180, 0.03798), (195, 0.03076), (210, 0.02360), (225, 0.01650),
    (240, 0.00947), (255, 0.00253),
)
PINCH_GAP_OPEN_M = PINCH_GAP_TABLE[0][1]
PINCH_GAP_CLOSED_M = PINCH_GAP_TABLE[-1][1]

J1_OPEN, J1_CLOSED = 0.0495, 0.6431  # rad, finger joint_1 at request 0 and 255
SCISSOR_MIN, SCISSOR_MAX = -0.178, 0.192  # rad
SCISSOR_ANGLE = {GripperMode.BASIC: 0.0, GripperMode.PINCH: 0.16, GripperMode.WIDE: SCISSOR_MIN,
                 GripperMode.SCISSOR: SCISSOR_MIN}
FORCE_MIN_N, FORCE_MAX_N = 15.0, 60.0
SPEED_MIN, SPEED_MAX = 0.022, 0.110  # m/s
ACTIVATION_S = 0.5  # s of sim time in gIMC 1
MODE_CHANGE_S = 0.4  # s of sim time in gIMC 2 (at least; until the scissor axis arrived)
AT_TOLERANCE = 3.0  # units of 0-255
STALL_RATE = 10.0  # units/s below which a finger counts as stopped
STALL_LAG = 12.0  # units the ramp may lead a finger before a stalled finger counts as blocked
SCISSOR_FORCE_MAX = 5.0  # N m, the scissor servo's force range (current scale)
FINGERS = ("a", "b", "c")
MOMENT_ARM_EVERY = 10  # physics steps between refreshes of the pad moment arm (grip force limit)
COUPLING = np.array([1.0, 0.25, -1.25])  # d(q1, q2, q3)/dq1 of one finger (the XML's equalities)
CURRENT_FULL_SCALE = 2.0 * FORCE_MAX_N * 0.106  # N m: summed joint_1 torque at 60 N, mid stroke


def pinch_gap_to_position(gap_m: float) -> int:
    """The position request (0–255) whose pinch pad gap is ``gap_m`` (m), by linear
    interpolation of `PINCH_GAP_TABLE`; `UsageError` outside [closed gap, open gap]."""
    if not np.isfinite(gap_m) or not PINCH_GAP_CLOSED_M <= gap_m <= PINCH_GAP_OPEN_M:
        raise UsageError(f"pinch gap {gap_m!r} m is outside the gripper's stroke "
                         f"[{PINCH_GAP_CLOSED_M}, {PINCH_GAP_OPEN_M}] m")
    positions = np.array([p for p, _ in PINCH_GAP_TABLE], dtype=float)[::-1]
    gaps = np.array([g for _, g in PINCH_GAP_TABLE])[::-1]
    return round(float(np.interp(gap_m, gaps, positions)))


class SimGripper:
    """A `twin.robot.interface.Gripper` on the attached MJCF gripper named with ``prefix``."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, prefix: str,
                 step: Callable[[int], None]) -> None:
        self.model, self.data, self._step = model, data, step
        try:
            self._close = model.actuator(prefix + "close").id
            self._scissor = model.actuator(prefix + "scissor").id
            self._q1 = [model.joint(f"{prefix}finger_{f}_joint_1").id for f in FINGERS]
            chain = [model.joint(f"{prefix}finger_a_joint_{k}").id for k in (1, 2, 3)]
            self._s = model.joint(prefix + "scissor_b").id
            self._pad_a = model.geom(prefix + "pad_a").id
            self._tcp = model.site(prefix + "tcp").id
        except KeyError as exc:
            raise UsageError(f"no Robotiq 3F with prefix {prefix!r} in the model ({exc})") from None
        self._phase = 0  # gIMC: 0 reset, 1 activating, 2 mode change, 3 ready
        self._phase_end = 0.0
        self._fault = 0
        self._go_to = False
        s = float(data.qpos[model.jnt_qposadr[self._s]])
        self._mode = min((GripperMode.BASIC, GripperMode.PINCH, GripperMode.WIDE),
                         key=lambda m: abs(SCISSOR_ANGLE[m] - s))
        self._cmd = GripperCommand(round(float(np.clip(self._finger_pos()[0], 0, 255))), 255, 150)
        self._ramp = float(self._cmd.position)
        self._scissor_target = s
        self._t = float(data.time)
        self._jac = np.zeros((3, model.nv))
        self._chain_dofs = np.array([model.jnt_dofadr[j] for j in chain])
        self._ticks, self._force_n, self._limit = 0, -1.0, 0.0
        self.update(self._t)  # hold the current pose until commanded

    # Finger ramp rate (position counts/s at speed bytes 0 and 255) identified on a real gripper
    # (`clutternav replay`, ``--robot-params``); None: Robotiq's nominal 22-110 mm/s over the stroke.
    rate_per_s: tuple[float, float] | None = None
    # Grip force limit × this factor (1: the manual's 15-60 N); a cell with other physics sets it
    # (`twin.sim.offsets.PhysicsOffsets`: a 3F whose current-to-force map is off).
    force_scale: float = 1.0

    # --- physics side -------------------------------------------------------------------------
    def update(self, t: float) -> None:
        """Advance the request ramp to sim time ``t`` and write the gripper's controls."""
        dt = min(max(t - self._t, 0.0), 0.05)
        self._t = t
        if self._phase in (1, 2) and t >= self._phase_end:
            s = self.data.qpos[self.model.jnt_qposadr[self._s]]
            if self._phase == 1 or abs(s - self._scissor_target) < 0.01:
                self._phase = 3
        if self.rate_per_s is not None:  # identified on the robot: counts/s at speed 0 and 255
            rate = self.rate_per_s[0] + (self.rate_per_s[1] - self.rate_per_s[0]) * self._cmd.speed / 255.0
        else:
            v_pad = SPEED_MIN + (SPEED_MAX - SPEED_MIN) * self._cmd.speed / 255.0
            rate = v_pad * 255.0 / ((PINCH_GAP_OPEN_M - PINCH_GAP_CLOSED_M) / 2.0)
        self._ramp += min(max(self._cmd.position - self._ramp, -rate * dt), rate * dt)  # scalar clip
        ctrl = self.data.ctrl
        if self._mode == GripperMode.SCISSOR and self._phase == 3:
            ctrl[self._close] = 0.0
            self._scissor_target = SCISSOR_MIN + (SCISSOR_MAX - SCISSOR_MIN) * self._ramp / 255.0
        else:
            ctrl[self._close] = self._ramp
        ctrl[self._scissor] = self._scissor_target
        force = (FORCE_MIN_N + (FORCE_MAX_N - FORCE_MIN_N) * self._cmd.force / 255.0) * self.force_scale
        self._ticks += 1
        if self._ticks % MOMENT_ARM_EVERY == 0 or force != self._force_n:
            # The moment arm changes slowly with the finger angle: refresh it every few steps.
            self._limit, self._force_n = 2.0 * force * self._moment_arm(), force
        self.model.actuator_forcerange[self._close] = (-self._limit, self._limit)

    def _moment_arm(self) -> float:
        """dx_pad/dq1 (m/rad): speed of pad A along the tcp x axis per unit joint_1 speed, for
        the coupled motion dq = (1, 0.25, -1.25) of finger A's three joints."""
        m, d = self.model, self.data
        mujoco.mj_jac(m, d, self._jac, None, d.geom_xpos[self._pad_a], m.geom_bodyid[self._pad_a])
        v = self._jac[:, self._chain_dofs] @ COUPLING
        x_tcp = d.site_xmat[self._tcp].reshape(3, 3)[:, 0]
        return max(abs(float(v @ x_tcp)), 0.02)

    def _finger_pos(self) -> np.ndarray:
        """Finger A, B, C positions (0–255, float) from joint_1."""
        q = self.data.qpos[self.model.jnt_qposadr[self._q1]]
        return (q - J1_OPEN) / (J1_CLOSED - J1_OPEN) * 255.0

    def _scissor_pos(self) -> float:
        s = float(self.data.qpos[self.model.jnt_qposadr[self._s]])
        return (s - SCISSOR_MIN) / (SCISSOR_MAX - SCISSOR_MIN) * 255.0

    # --- register side ------------------------------------------------------------------------
    def status(self) -> GripperStatus:
        """The status registers, decoded (see the module docstring for the detection rule)."""
        m, d = self.model, self.data
        pos = self._finger_pos()
        rate = np.abs(d.qvel[m.jnt_dofadr[self._q1]]) * 255.0 / (J1_CLOSED - J1_OPEN)
        s_pos = self._scissor_pos()
        s_rate = abs(d.qvel[m.jnt_dofadr[self._s]]) * 255.0 / (SCISSOR_MAX - SCISSOR_MIN)
        s_req = (self._scissor_target - SCISSOR_MIN) / (SCISSOR_MAX - SCISSOR_MIN) * 255.0
        scissor_mode = self._mode == GripperMode.SCISSOR
        finger_req = 0.0 if scissor_mode else float(self._cmd.position)
        finger_ramp = 0.0 if scissor_mode else self._ramp
        det = [self._detect(p, r, finger_req, finger_ramp) for p, r in zip(pos, rate, strict=True)]
        s_det = self._detect(s_pos, s_rate, s_req, s_req)
        axes = [s_det] if scissor_mode else det
        if not self._go_to or self._phase != 3:
            motion = MotionStatus.AT_REQUEST if self._phase == 3 else MotionStatus.MOVING
        elif any(a == ObjectDetection.MOVING for a in axes):
            motion = MotionStatus.MOVING
        else:
            early = sum(a in (ObjectDetection.CONTACT_CLOSING, ObjectDetection.CONTACT_OPENING)
                        for a in axes)
            motion = (MotionStatus.AT_REQUEST if early == 0 else MotionStatus.ALL_STOPPED_EARLY
                      if early == len(axes) else MotionStatus.SOME_STOPPED_EARLY)
        cur = int(min(255, round(255 * abs(float(d.actuator_force[self._close]))
                                 / CURRENT_FULL_SCALE)))
        s_cur = int(min(255, round(255 * abs(float(d.actuator_force[self._scissor]))
                                   / SCISSOR_FORCE_MAX)))
        clip = lambda x: int(np.clip(round(x), 0, 255))  # noqa: E731
        req = self._cmd.position
        return GripperStatus(
            activated=self._phase > 0, mode=self._mode, go_to=self._go_to,
            init_status=self._phase, motion=motion,
            detection=(int(det[0]), int(det[1]), int(det[2]), int(s_det)), fault=self._fault,
            position_request=(req, req, req, clip(s_req)),
            position=(clip(pos[0]), clip(pos[1]), clip(pos[2]), clip(s_pos)),
            current=(cur, cur, cur, s_cur))

    def _detect(self, pos: float, rate: float, request: float, ramp: float) -> ObjectDetection:
        if abs(pos - request) <= AT_TOLERANCE and ramp == request:
            return ObjectDetection.AT_REQUEST
        # a finger is blocked when the ramp has run past it towards the request (not when a
        # ramp left beyond a contact by an earlier close lies behind it)
        blocked = ramp == request or ((ramp - pos) * (request - pos) > 0 and abs(ramp - pos) > STALL_LAG)
        if self._go_to and self._phase == 3 and blocked and rate < STALL_RATE:
            return (ObjectDetection.CONTACT_CLOSING if request > pos
                    else ObjectDetection.CONTACT_OPENING)
        return ObjectDetection.MOVING

    # --- commands -----------------------------------------------------------------------------
    def activate(self, timeout_s: float = 5.0) -> GripperStatus:
        """rACT 0 -> 1: clears a fault, opens the fingers, ready after `ACTIVATION_S`."""
        check_timeout(timeout_s)
        if self._phase == 3 and self._fault == 0:
            return self.status()
        self._fault, self._go_to = 0, False
        self._cmd = GripperCommand(0, 255, self._cmd.force)
        self._phase, self._phase_end = 1, float(self.data.time) + ACTIVATION_S
        return self._wait(lambda: self._phase == 3, timeout_s)

    def set_mode(self, mode: GripperMode | str, timeout_s: float = 5.0) -> GripperStatus:
        """rMOD: open, turn the scissor axis to the mode's angle; blocks until gIMC = 3."""
        new = parse_mode(mode)
        check_timeout(timeout_s)
        self._check_ready()
        if new == self._mode:
            return self.status()
        self._mode, self._go_to = new, False
        self._cmd = GripperCommand(0, 255, self._cmd.force)
        self._scissor_target = SCISSOR_ANGLE[new]
        self._phase, self._phase_end = 2, float(self.data.time) + MODE_CHANGE_S
        return self._wait(lambda: self._phase == 3, timeout_s)

    def move(self, position: int, speed: int = 255, force: int = 150, wait: bool = True,
             timeout_s: float = 5.0) -> GripperStatus:
        """rPRA/rSPA/rFRA with rGTO = 1; with ``wait`` steps until every axis stopped."""
        cmd = GripperCommand(position, speed, force)  # raises MotionRejected on bad values
        check_timeout(timeout_s)
        check_wait(wait)
        self._check_ready()
        pos = float(np.mean(self._finger_pos()))
        if (cmd.position - pos) * (self._ramp - pos) < 0:
            # a reversal (open after a close that stalled on an object) starts where the fingers
            # are, as on the real gripper, not from a request ramp that ran on past the contact
            self._ramp = pos
        self._cmd = GripperCommand(int(cmd.position), int(cmd.speed), int(cmd.force))
        self._go_to = True
        if not wait:
            return self.status()
        return self._wait(lambda: self.status().motion != MotionStatus.MOVING, timeout_s, hold=2)

    def inject_fault(self, code: int) -> None:
        """Report gFLT ``code`` (1–15) from now on and refuse commands; 0 clears the fault.
        `activate` also clears it (as rACT reset does on the real gripper)."""
        if not isinstance(code, int | np.integer) or not 0 <= int(code) <= 15:
            raise MotionRejected(f"fault code must be an integer in 0..15, got {code!r}")
        self._fault = int(code)

    def _check_ready(self) -> None:
        if self._fault:
            raise MotionRejected(f"gripper fault 0x{self._fault:X}; activate() to clear it")
        if self._phase != 3:
            raise MotionRejected(f"gripper not ready (gIMC={self._phase}); call activate() and "
                                 "wait for the mode change to finish")

    def _wait(self, done: Callable[[], bool], timeout_s: float, hold: int = 1,
              chunk: int = 5) -> GripperStatus:
        """Step physics in chunks of ``chunk`` steps until ``done()`` held ``hold`` times in a
        row or ``timeout_s`` of sim time passed."""
        t_end = float(self.data.time) + timeout_s
        streak = 0
        while float(self.data.time) < t_end:
            self._step(chunk)
            streak = streak + 1 if done() else 0
            if streak >= hold:
                break
        return self.status()

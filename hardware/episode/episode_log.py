"""Rerun logging of a hardware episode: the measured robot under ``real/``, the twin under ``twin/``.

Both roots draw the twin's MuJoCo model (`twin.viz.MujocoLogger`) in the robot base frame on the
``sim_time`` timeline (the twin's sim time; measured samples at ``t0_sim + τ``, see
`hardware.episode.shadow`). ``real/`` gets the measured joints (RTDE) and gripper position (Modbus
status, finger joint_1 from the 0–255 scale), with the objects drawn as observed boxes and the
camera cloud; ``twin/`` gets every body of the twin. Both are framed on the work cell
(`twin.viz.CELL`): objects outside it (the real root's unused object bodies, objects the twin
deleted) are not drawn, so the views are not stretched to the parking place.
Scalars: ``tracking/joint_error_rad/j0..5``,
``tracking/tcp_error_mm``, ``gripper/real_position``, ``gripper/twin_position``. Events (phases,
outcomes, faults) are text logs under ``events``.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
import rerun as rr

from hardware.episode.shadow import MotionTrace
from twin.geometry.box import Box
from twin.rl.observe import Observation
from twin.robot.interface import JOINT_NAMES, GripperStatus
from twin.robot.sim_gripper import FINGERS, J1_CLOSED, J1_OPEN
from twin.robot.ur_kinematics import fk_dh
from twin.sim.compose import ARM_PREFIX, GRIPPER_PREFIX
from twin.sim.scene import PARK_Z
from twin.skill.rig import Rig
from twin.viz import CELL, MujocoLogger, log_boxes, log_points, log_scalar

TWIN_PERIOD_S = 0.04  # s of sim time between twin poses (25 Hz)


class EpisodeLog:
    def __init__(self, stream: rr.RecordingStream, twin: Rig, T_flange_tcp: np.ndarray) -> None:
        self.stream, self.twin, self.T_flange_tcp = stream, twin, T_flange_tcp
        m = twin.scene.model
        self.real = MujocoLogger(stream, m, root="real", cell=CELL)
        self.twin_log = MujocoLogger(stream, m, root="twin", cell=CELL)
        self._data = mujoco.MjData(m)
        self._data.qpos[:] = twin.scene.data.qpos
        for name in twin.scene.object_names:  # the real root shows observed boxes, not the twin's objects
            adr = m.jnt_qposadr[m.body_jntadr[twin.scene.body_id(name)]]
            self._data.qpos[adr: adr + 3] = [10.0, 0.0, PARK_Z]
        self._arm_q = [m.jnt_qposadr[m.joint(ARM_PREFIX + j).id] for j in JOINT_NAMES]
        self._j1 = [m.jnt_qposadr[m.joint(f"{GRIPPER_PREFIX}finger_{f}_joint_1").id] for f in FINGERS]
        self._last = -1e9
        twin.scene.controllers.append(self._tick)
        self.log_twin()

    def _tick(self, t: float) -> None:
        if t - self._last >= TWIN_PERIOD_S:
            self.log_twin()

    def log_twin(self) -> None:
        sc = self.twin.scene
        self.twin_log.log_state(sc.data, time_s=sc.time)
        self._last = sc.time

    def motion(self, trace: MotionTrace) -> None:
        err = trace.errors()
        for k, (t, q) in enumerate(zip(trace.meas_t, trace.meas_q, strict=True)):
            self._data.qpos[self._arm_q] = q
            self.real.log_state(self._data, time_s=trace.t0_sim + float(t))
            for j in range(6):
                log_scalar(self.stream, f"tracking/joint_error_rad/j{j}", float(err[k, j]))
            qp = trace.predicted_at(np.array([t]))[0]
            e_mm = np.linalg.norm((fk_dh(q) @ self.T_flange_tcp)[:3, 3] - (fk_dh(qp) @ self.T_flange_tcp)[:3, 3])
            log_scalar(self.stream, "tracking/tcp_error_mm", float(e_mm) * 1000.0)
        self.log_twin()

    def gripper(self, what: str, real: GripperStatus, twin: GripperStatus) -> None:
        self.stream.set_time("sim_time", duration=self.twin.scene.time)
        a = J1_OPEN + (J1_CLOSED - J1_OPEN) * np.array(real.position[:3]) / 255.0
        self._data.qpos[self._j1] = a
        self.real.log_state(self._data, time_s=self.twin.scene.time)
        log_scalar(self.stream, "gripper/real_position", float(real.position[0]))
        log_scalar(self.stream, "gripper/twin_position", float(twin.position[0]))
        if real.object_held != twin.object_held:
            self.event(f"gripper disagreement after {what}: real held={real.object_held}, twin held={twin.object_held}",
                       "WARN")

    def observation(self, obs: Observation, cloud: np.ndarray | None) -> None:
        self.stream.set_time("sim_time", duration=self.twin.scene.time)
        boxes: list[Box] = [b for b in obs.boxes if b is not None]
        log_boxes(self.stream, "real/observed/boxes", boxes, color=(255, 160, 0))
        if cloud is not None and len(cloud):
            log_points(self.stream, "real/camera/cloud", cloud, colors=(120, 160, 220), radius=0.002)

    def event(self, text: str, level: str = "INFO", **fields: Any) -> None:
        self.stream.set_time("sim_time", duration=self.twin.scene.time)
        extra = " ".join(f"{k}={v}" for k, v in fields.items())
        self.stream.log("events", rr.TextLog(f"{text} {extra}".strip(), level=level))

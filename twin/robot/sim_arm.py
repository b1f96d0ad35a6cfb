"""`SimArm`: the UR5e of the twin behind the `twin.robot.interface.Arm` protocol.

A motion is planned first, then executed. Planning is kinematic (`twin.robot.ik.ArmIK`): ``move_j``
interpolates in joint space on UR's trapezoid; ``move_l`` walks the straight TCP line
``p(s) = p0 + s (p1 − p0)``, ``R(s) = R0 exp(s log(R0ᵀ R1))`` with ``s`` on a trapezoid over the
path length, one differential-IK tick per ``control_dt`` with joint, velocity and collision
limits. A plan that strays from the line by more than ``line_tol`` or ends away from the goal is
refused with a typed failure before anything moves. Execution plays the joint plan to the
position servos (linear between ticks, every physics step) while the physics runs, then waits
for the servos to converge. With ``set_servo`` (`twin.robot.servo`: an identified robot's command
latency and first-order joint bandwidth, ``--robot-params``) the plan passes through that model
before the MuJoCo servos, and the wait for convergence grows by ``L + 5 / (2π f_min)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from twin.geometry.box import Box
from twin.geometry.transforms import (
    T_to_pose,
    matrix_to_rotvec,
    orientation_error,
    pose_to_T,
    rotvec_to_matrix,
)
from twin.robot import interface as itf
from twin.robot.contact import tool_geoms
from twin.robot.ik import OBSTACLE_SLOTS, ArmIK
from twin.robot.interface import MotionFailure, MotionResult
from twin.robot.profiles import joint_trajectory, trapezoid
from twin.robot.servo import ServoFilter, ServoParams
from twin.robot.ur_kinematics import joint_limit_failure
from twin.sim.scene import Scene

ROT_LEVER = 0.15  # m; a rotation of θ counts as θ·ROT_LEVER of path length for the profile


@dataclass
class Plan:
    """Joint targets ``q[k]`` at times ``k·dt`` (s) and the TCP path they realise."""

    dt: float
    q: np.ndarray  # (K, 6)
    tcp_path: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (K, 3)

    @property
    def duration(self) -> float:
        return (len(self.q) - 1) * self.dt

    def at(self, t: float) -> np.ndarray:
        x = min(max(t / self.dt, 0.0), len(self.q) - 1.0)
        k = min(int(x), len(self.q) - 2) if len(self.q) > 1 else 0
        if len(self.q) == 1:
            return self.q[0]
        a = x - k
        return (1 - a) * self.q[k] + a * self.q[k + 1]


class SimArm:
    """Implements `twin.robot.interface.Arm` on a `Scene` (which must contain the robot)."""

    def __init__(self, scene: Scene, control_dt: float = 0.02, line_tol: float = 0.002,
                 goal_tol: float = 0.001, settle_tol: float = 0.0005, settle_max_s: float = 0.5) -> None:
        if not scene.with_robot:
            raise ValueError("SimArm needs a scene with the robot")
        self.scene = scene
        objects = list(scene.specs.values())
        self.ik = ArmIK(objects, scene.data.qpos[scene.arm_qadr].copy(), box_slots=OBSTACLE_SLOTS - len(objects))
        self.control_dt, self.line_tol, self.goal_tol = control_dt, line_tol, goal_tol
        self.settle_tol, self.settle_max_s = settle_tol, settle_max_s
        self._site = scene.model.site(scene.gripper_prefix + "tcp").id
        self.q_cmd = scene.data.qpos[scene.arm_qadr].copy()
        self._plan: Plan | None = None
        self._t0 = 0.0
        self.ignore: set[str] = set()  # objects that are not obstacles (the one being grasped)
        # Perception mode: the obstacles are these estimated boxes (set by the caller from the
        # observation), never the scene's true poses; None: ground truth (source "truth").
        self.obstacle_boxes: list[Box] | None = None
        self.last_plan: Plan | None = None
        self.executed: list[tuple[float, Plan]] = []  # (start sim time, plan) of every motion run
        self._servo: ServoFilter | None = None
        self.ik_time_s = 0.0  # wall time spent planning (for benchmarks)
        self.tool = tool_geoms(scene.model, scene.gripper_prefix)  # geoms whose contacts load the TCP
        scene.controllers.append(self.update)

    # ---- state ----------------------------------------------------------------------------
    def actual_q(self) -> np.ndarray:
        return self.scene.data.qpos[self.scene.arm_qadr].copy()

    def T_base_tcp(self) -> np.ndarray:
        d = self.scene.data
        T = np.eye(4)
        T[:3, :3] = d.site_xmat[self._site].reshape(3, 3)
        T[:3, 3] = d.site_xpos[self._site]
        return T

    def actual_tcp_pose(self) -> np.ndarray:
        return T_to_pose(self.T_base_tcp())

    def update(self, t: float) -> None:
        """Scene controller: feed the servo targets of the running plan (or hold q_cmd)."""
        if self._plan is not None:
            self.q_cmd = self._plan.at(t - self._t0)
        q = self.q_cmd if self._servo is None else self._servo(t, self.q_cmd)
        self.scene.data.ctrl[self.scene.arm_actuators] = q

    def set_servo(self, params: ServoParams | None) -> None:
        """Model the robot's servo (latency, bandwidth) between the plan and the joints; None: off."""
        self._servo = None if params is None else ServoFilter(params, self.q_cmd)
        if params is not None and params.bandwidth_hz is not None:
            self._servo_wait = params.latency_s + 5.0 / (2 * np.pi * min(params.bandwidth_hz))
        else:
            self._servo_wait = 0.0 if params is None else params.latency_s

    _servo_wait = 0.0  # s added to settle_max_s by the servo model

    def stop(self) -> None:
        """Hold the current commanded position (a plan in progress is dropped)."""
        self._plan = None

    def _update_obstacles(self) -> None:
        """Collision model for planning: the estimated boxes when given, else the truth."""
        if self.obstacle_boxes is not None:
            self.ik.set_obstacle_boxes(self.obstacle_boxes, self.ignore)
        else:
            self.ik.set_obstacles(self._true_obstacle_poses(), self.ignore)

    def inside_obstacles(self) -> bool:
        """Whether the arm at its measured joints is inside one of its planning obstacles
        (`twin.robot.ik.ArmIK.inside`): a guarded move then does not back off."""
        self._update_obstacles()
        return self.ik.inside(self.actual_q())

    def _true_obstacle_poses(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Ground truth (source "truth" only): every present object's pose."""
        return {n: (self.scene.pos(n), self.scene.quat(n)) for n in self.scene.present}

    # ---- motions --------------------------------------------------------------------------
    def move_j(self, q: np.ndarray | list[float], speed: float = itf.DEFAULT_JOINT_SPEED,
               accel: float = itf.DEFAULT_JOINT_ACCEL) -> MotionResult:
        q = itf.check_joints(q, "move_j")
        itf.check_speed(speed, accel, joint_space=True)
        if (beyond := joint_limit_failure(q)) is not None:
            return beyond
        duration, q_at = joint_trajectory(self.q_cmd, q, speed, accel)
        n = max(int(np.ceil(duration / self.control_dt)), 1)
        qs = np.array([q_at(k * duration / n) for k in range(n + 1)])
        plan = Plan(duration / n if duration > 0 else self.control_dt, qs)
        plan.tcp_path = np.array([self.ik.tcp(x)[:3, 3] for x in qs[:: max(1, n // 50)]])
        return self.execute(plan, self.ik.tcp(q))

    def move_j_pose(self, pose: np.ndarray | list[float], speed: float = itf.DEFAULT_JOINT_SPEED,
                    accel: float = itf.DEFAULT_JOINT_ACCEL) -> MotionResult:
        """UR's ``movej`` with a pose target: joint-space motion to an IK solution — the nearer to
        the commanded joints of those found from them and from home — for transits, where the
        TCP's path does not matter. The joint path is checked for collisions at 20 samples
        before anything moves."""
        pose = itf.check_pose(pose, "move_j_pose")
        itf.check_speed(speed, accel, joint_space=True)
        self._update_obstacles()
        found = [r for r in (self.ik.solve(pose_to_T(pose), seed, collisions=False)
                             for seed in (self.q_cmd, self.ik.home_q)) if r.ok]
        if not found:
            return MotionResult.failed(MotionFailure.UNREACHABLE, f"no IK solution for {np.round(pose, 3).tolist()}")
        res = min(found, key=lambda r: float(np.max(np.abs(r.q - self.q_cmd))))  # the nearest solution
        for a in np.linspace(0.0, 1.0, 20):
            if self.ik.clearance((1 - a) * self.q_cmd + a * res.q) < 0.0:
                return MotionResult.failed(MotionFailure.COLLISION, f"joint path collides at {a:.0%} of the way")
        return self.move_j(res.q, speed, accel)

    def move_l(self, pose: np.ndarray | list[float], speed: float = itf.DEFAULT_TOOL_SPEED,
               accel: float = itf.DEFAULT_TOOL_ACCEL) -> MotionResult:
        pose = itf.check_pose(pose, "move_l")
        itf.check_speed(speed, accel, joint_space=False)
        plan_or_fail = self.plan_line(pose_to_T(pose), speed, accel)
        if isinstance(plan_or_fail, MotionResult):
            return plan_or_fail
        return self.execute(plan_or_fail, pose_to_T(pose))

    def plan_line(self, T_goal: np.ndarray, speed: float, accel: float) -> Plan | MotionResult:
        """Kinematic plan of a straight TCP line from the commanded pose to ``T_goal``."""
        import time

        t_wall = time.perf_counter()
        try:
            self._update_obstacles()  # perception: the perceived boxes, never the true poses
            return plan_line(self.ik, self.q_cmd, None, self.ignore, T_goal, speed, accel,
                             self.control_dt, self.line_tol, self.goal_tol)
        finally:
            self.ik_time_s += time.perf_counter() - t_wall

    def move_until_contact(self, pose: np.ndarray | list[float], speed: float = itf.DEFAULT_TOOL_SPEED,
                           accel: float = itf.DEFAULT_TOOL_ACCEL, force: float = itf.DEFAULT_CONTACT_FORCE
                           ) -> MotionResult:
        """A straight line that stops on contact (`twin.robot.guarded`): ``guarded`` says how it
        ended (contact at ``force`` N, arrived, held up, back-off failed); ``ok`` for the first two."""
        from twin.robot.guarded import guarded_line

        pose = itf.check_pose(pose, "move_until_contact")
        itf.check_speed(speed, accel, joint_space=False)
        itf.check_contact_force(force)
        return guarded_line(self, pose, speed, accel, force)

    def actual_tcp_force(self) -> np.ndarray:
        """External wrench on the tool ``[Fx, Fy, Fz, 0, 0, 0]`` (N, base frame; torques not
        modelled), as the controller's ``actual_TCP_force``."""
        from twin.robot.contact import external_force

        return np.concatenate([external_force(self.scene.model, self.scene.data, self.tool), np.zeros(3)])

    # ---- execution ------------------------------------------------------------------------
    def begin(self, plan: Plan) -> None:
        """Start streaming ``plan`` to the servos (the physics is stepped by the caller)."""
        self.last_plan = plan
        self.executed.append((self.scene.time, plan))
        self._plan, self._t0 = plan, self.scene.time

    def hold(self) -> None:
        """Stop streaming and hold the measured joints (after a contact)."""
        self._plan = None
        self.q_cmd = self.actual_q()

    def end(self, plan: Plan) -> None:
        self._plan = None
        self.q_cmd = plan.q[-1].copy()

    def converged(self, T_goal: np.ndarray) -> bool:
        gap = float(np.linalg.norm(self.T_base_tcp()[:3, 3] - T_goal[:3, 3]))
        return gap < self.settle_tol and float(np.max(np.abs(self.scene.data.qvel[self.scene.arm_dofadr]))) < 0.01

    def finish(self, T_goal: np.ndarray, t_start: float) -> MotionResult:
        """Wait (bounded) for the servos to converge on the goal, then judge the motion."""
        sc = self.scene
        t_end = sc.time + self.settle_max_s + self._servo_wait
        while sc.time < t_end and not self.converged(T_goal):
            sc.step(5)
        err = float(np.linalg.norm(self.T_base_tcp()[:3, 3] - T_goal[:3, 3]))
        rot = orientation_error(self.T_base_tcp()[:3, :3], T_goal[:3, :3])
        duration = sc.time - t_start
        if err > 0.005 or rot > np.radians(2.0):
            self.hold()  # as a UR after a protective stop: the target becomes where the arm is
            msg = f"TCP blocked {err * 1000:.1f} mm / {np.degrees(rot):.1f}° from the goal"
            return MotionResult.failed(MotionFailure.COLLISION, msg, duration)
        return MotionResult.success(duration)

    def execute(self, plan: Plan, T_goal: np.ndarray) -> MotionResult:
        sc = self.scene
        t_start = sc.time
        self.begin(plan)
        sc.step(int(np.ceil(plan.duration / sc.model.opt.timestep)))
        self.end(plan)
        return self.finish(T_goal, t_start)


def plan_line(ik: ArmIK, q0: np.ndarray, poses: dict[str, tuple[np.ndarray, np.ndarray]] | None, ignore: set[str],
              T_goal: np.ndarray, speed: float, accel: float, control_dt: float = 0.02, line_tol: float = 0.002,
              goal_tol: float = 0.001) -> Plan | MotionResult:
    """The straight TCP line from joints ``q0`` (rad) to ``T_goal`` (T_base_tcp, m) with the
    objects at ``poses`` (name -> (pos m, quat wxyz), base frame) as obstacles, less ``ignore``:
    one `ArmIK.step` per ``control_dt`` along the trapezoid; a typed failure if the line strays
    by more than ``line_tol`` m or the goal is missed. ``poses=None``: the obstacles already set
    on ``ik`` (e.g. perceived boxes, `ArmIK.set_obstacle_boxes`). The one planner of `SimArm`
    and of the real arm, whose driver plans with it on the twin's model."""
    if poses is not None:
        ik.set_obstacles(poses, ignore)
    q_start = np.asarray(q0, float).copy()
    T0 = ik.tcp(q_start)
    p0, p1 = T0[:3, 3], T_goal[:3, 3]
    w = matrix_to_rotvec(T0[:3, :3].T @ T_goal[:3, :3])
    length = max(float(np.linalg.norm(p1 - p0)), float(np.linalg.norm(w)) * ROT_LEVER)
    prof = trapezoid(length, speed, accel)
    n = max(int(np.ceil(prof.duration / control_dt)), 1)
    dt = prof.duration / n if prof.duration > 0 else control_dt
    q = q_start.copy()
    qs, path = [q.copy()], [p0.copy()]
    for k in range(1, n + 1):
        s = prof.s(k * dt) / length if length > 0 else 1.0
        Tk = np.eye(4)
        Tk[:3, :3] = T0[:3, :3] @ rotvec_to_matrix(s * w)
        Tk[:3, 3] = p0 + s * (p1 - p0)
        q = ik.step(q, Tk, dt)
        T = ik.tcp(q)
        dev = float(np.linalg.norm(T[:3, 3] - Tk[:3, 3]))
        if dev > line_tol:
            free = ik.step(qs[-1], Tk, dt, collisions=False)
            blocked = float(np.linalg.norm(ik.tcp(free)[:3, 3] - Tk[:3, 3])) < dev * 0.5
            why = MotionFailure.COLLISION if blocked else MotionFailure.UNREACHABLE
            return MotionResult.failed(why, f"line leaves the path by {dev * 1000:.1f} mm at s={s:.2f}")
        qs.append(q.copy())
        path.append(T[:3, 3].copy())
    res = ik.solve(T_goal, q, iters=60, dt=dt if dt > 0 else control_dt)
    if not res.ok and (res.pos_err > goal_tol or res.rot_err > np.radians(0.5)):
        msg = f"goal missed by {res.pos_err * 1000:.1f} mm / {np.degrees(res.rot_err):.2f}°"
        return MotionResult.failed(MotionFailure.UNREACHABLE, msg)
    qs[-1] = res.q
    if (beyond := joint_limit_failure(res.q)) is not None:
        return MotionResult.failed(MotionFailure.JOINT_LIMIT, f"the line ends beyond the limits: {beyond.message}")
    return Plan(dt if dt > 0 else control_dt, np.array(qs), np.array(path))

"""Differential IK with mink on a kinematic copy of the arm: reach poses, plan straight lines.

The IK model is the scene composed with ``obstacles_only``: the arm's six joints are its only
degrees of freedom, the gripper is rigid and open (its collision envelope), the objects are fixed
mocap boxes moved to the scene's current poses before each plan. Each tick solves

    min_v  ‖J_tcp v − e_tcp/dt‖²_W + ‖v − (q_home − q)/dt‖²_w_posture
    s.t.   joint position limits, |v_i| ≤ v_max_i, distance(tool/forearm, obstacles) ≥ d_min,
           distance(gripper, shoulder/upper arm/forearm) ≥ d_min (self-collision)

(mink's `FrameTask`, `PostureTask`, `ConfigurationLimit`, `VelocityLimit`,
`CollisionAvoidanceLimit`, solved with daqp) and integrates ``q += v dt``. The position limits
are the cell's (`cell_limits`): without them the differential IK can wander into
configurations (the shoulder folded back, the base wound up) from which nearby poses are out of
reach. Frames: the target is
``T_base_tcp`` (4×4, base = world), the TCP is the gripper's ``tcp`` site.
"""

from __future__ import annotations

from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from twin.errors import MotionRejected
from twin.geometry.box import Box
from twin.robot.interface import JOINT_NAMES
from twin.robot.ur_kinematics import JOINT_VEL_LIMIT
from twin.sim.compose import ARM_PREFIX, GRIPPER_PREFIX, ObjectSpec, compile_model, compose

STATIC_OBSTACLES = ("table_top", "bin_floor", "bin_wall_px", "bin_wall_nx", "bin_wall_py", "bin_wall_ny")
MOVING_LINKS = ("upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link")
SELF_LINKS = ("shoulder_link", "upper_arm_link", "forearm_link")  # the gripper must keep clear of these
FINGER_GEOM_KEYS = ("finger_", "pad_")
INSIDE_DEPTH = 0.005  # m: deeper than this into an obstacle, the arm is *inside* it (contacts never reach it)
OBSTACLE_SLOTS = 40  # box slots for estimated obstacles (as many as the policy's N_max detections)
PARKED = (10.0, 0.0, -5.0)  # m: where an unused obstacle slot waits, out of everything


STALL_ITERS = 40  # IK iterations without a STALL_GAIN improvement that end a solve as failed
STALL_GAIN = 0.002
ROT_WEIGHT = 0.1  # m per rad, weighing the orientation error in the progress test


def _angle(A: np.ndarray, B: np.ndarray) -> float:
    """Angle (rad) of the rotation Aᵀ B: atan2(|vee(M − Mᵀ)|/2, (tr M − 1)/2) for M = Aᵀ B (no
    input checks: the IK's own matrices, in its inner loop)."""
    M = A.T @ B
    s = 0.5 * float(np.linalg.norm([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]]))
    return float(np.arctan2(s, 0.5 * (float(np.trace(M)) - 1.0)))


def cell_limits(home_q: np.ndarray) -> dict[str, tuple[float, float]]:
    """Joint ranges the planner keeps to in this cell (rad), inside UR's ±2π: the base within half
    a turn of its home angle (no winding up), the shoulder lifting the upper arm above the
    shoulder's horizontal plane (the arm never folds down behind or under its pedestal)."""
    pan = float(home_q[0])
    return {"shoulder_pan_joint": (pan - np.pi, pan + np.pi), "shoulder_lift_joint": (-np.pi, 0.0)}


@dataclass(frozen=True)
class IKResult:
    q: np.ndarray
    ok: bool
    pos_err: float  # m
    rot_err: float  # rad
    iters: int


class ArmIK:
    """mink IK for the UR5e + rigid 3F; obstacles are the scene's objects as mocap boxes."""

    def __init__(self, objects: list[ObjectSpec], home_q: np.ndarray, min_distance: float = 0.004,
                 detection_distance: float = 0.04, posture_cost: float = 1e-3, box_slots: int = 0) -> None:
        # ``box_slots`` spare box slots (after the objects') take estimated boxes beyond the objects' count
        spare = [ObjectSpec(f"_slot_{k:02d}", (0.08, 0.08, 0.08), PARKED) for k in range(max(box_slots, 0))]
        objects = [*objects, *spare]
        self.model = compile_model(compose(objects, with_robot=True, obstacles_only=True))
        self.home_q = np.asarray(home_q, float)
        for joint, (lo, hi) in cell_limits(self.home_q).items():  # the planner's envelope, tighter than UR's
            self.model.jnt_range[self.model.joint(ARM_PREFIX + joint).id] = (lo, hi)
        self.cfg = mink.Configuration(self.model)
        self.frame = mink.FrameTask(GRIPPER_PREFIX + "tcp", "site", position_cost=1.0,
                                    orientation_cost=0.5, lm_damping=1e-3)
        self.posture = mink.PostureTask(self.model, cost=posture_cost)
        self.posture.set_target(self.home_q)
        self.velocity = mink.VelocityLimit(
            self.model,
            {ARM_PREFIX + j: float(v) for j, v in zip(JOINT_NAMES, np.broadcast_to(JOINT_VEL_LIMIT, 6), strict=True)},
        )
        self.joint_limits = mink.ConfigurationLimit(self.model)
        m = self.model
        self._mocap = {o.name: int(m.body_mocapid[m.body(o.name).id]) for o in objects}
        self._object_geoms = {o.name: [g for g in range(m.ngeom) if m.geom_bodyid[g] == m.body(o.name).id]
                              for o in objects}
        robot_bodies = {m.body(ARM_PREFIX + b).id for b in MOVING_LINKS}
        grip_root = m.site(GRIPPER_PREFIX + "tcp").bodyid
        for b in range(m.nbody):  # the gripper's bodies: everything below its attachment
            if m.body(b).name.startswith(GRIPPER_PREFIX) or b == grip_root:
                robot_bodies.add(b)
        # Fingers are left out: the IK model's rigid gripper is fully open, wider than the pinch is
        # opened for a grasp; the grasp planner checks the fingers at the real opening instead.
        self.robot_geoms = [g for g in range(m.ngeom)
                            if m.geom_bodyid[g] in robot_bodies and m.geom_contype[g] != 0
                            and not any(k in m.geom(g).name for k in FINGER_GEOM_KEYS)]
        self.static_geoms = [m.geom(n).id for n in STATIC_OBSTACLES]
        # self-collision: the gripper (open, rigid) folding back onto the shoulder / upper arm / forearm
        arm_near_base = {m.body(ARM_PREFIX + b).id for b in SELF_LINKS}
        self.self_pairs = ([g for g in range(m.ngeom) if m.geom_bodyid[g] in arm_near_base and m.geom_contype[g]],
                           [g for g in range(m.ngeom) if m.geom_contype[g] and (
                               m.body(int(m.geom_bodyid[g])).name.startswith(GRIPPER_PREFIX)
                               or m.geom_bodyid[g] == grip_root)])
        self.min_distance, self.detection_distance = min_distance, detection_distance
        self._ignore: frozenset[str] = frozenset()
        self._present: list[str] = [o.name for o in objects]
        self._limit_cache: dict[tuple[tuple[str, ...], frozenset[str]], list[mink.Limit]] = {}
        self._limits = self._make_limits()

    def _make_limits(self) -> list[mink.Limit]:
        """The limits for the current obstacle set, built once per (present, ignored) set: the
        collision limit holds geom pairs only, their poses are read from the IK data each tick."""
        key = (tuple(self._present), self._ignore)
        if key not in self._limit_cache:
            if len(self._limit_cache) > 256:
                self._limit_cache.clear()
            self._limit_cache[key] = self._build_limits()
        return self._limit_cache[key]

    def _build_limits(self) -> list[mink.Limit]:
        obstacles = list(self.static_geoms)
        for name in self._present:
            if name not in self._ignore:
                obstacles += self._object_geoms[name]
        collision = mink.CollisionAvoidanceLimit(
            self.model, [(self.robot_geoms, obstacles), self.self_pairs],
            minimum_distance_from_collisions=self.min_distance,
            collision_detection_distance=self.detection_distance)
        return [self.joint_limits, self.velocity, collision]

    def set_obstacles(self, poses: dict[str, tuple[np.ndarray, np.ndarray]], ignore: set[str]) -> None:
        """Move the mocap obstacles to ``poses`` (name -> (pos, quat)); objects not in ``poses``
        or in ``ignore`` are not obstacles."""
        for name, mid in self._mocap.items():
            pos, quat = poses.get(name, (np.array(PARKED), np.array([1.0, 0, 0, 0])))
            self.cfg.data.mocap_pos[mid] = pos
            self.cfg.data.mocap_quat[mid] = quat
        self._present = [n for n in poses if n in self._mocap]
        self._ignore = frozenset(ignore)
        self._limits = self._make_limits()

    def set_obstacle_boxes(self, boxes: list[Box], ignore: set[str]) -> None:
        """Obstacles from *estimated* boxes (perception: no true poses or sizes): box k takes the
        k-th mocap slot, whose box geom is resized to ``box.size`` (base frame, m); unused
        slots go out of the way; boxes named in ``ignore`` (the grasped one) are left out.
        A set the planner cannot take — more boxes than slots, a box with a non-finite pose or a
        size outside (0, 2] m — is refused (`MotionRejected`) rather than planned around in part."""
        m = self.model
        use = [b for b in boxes if b.name not in ignore]
        if len(use) > len(self._mocap):
            raise MotionRejected(f"planner obstacles: {len(use)} boxes, the planner has {len(self._mocap)} slots")
        for b in use:
            size = np.asarray(b.size, float)
            pose_ok = np.all(np.isfinite(b.pos)) and np.all(np.isfinite(b.quat)) and np.linalg.norm(b.quat) > 0.5
            if not (pose_ok and np.all(np.isfinite(size)) and np.all(size > 0) and np.all(size <= 2.0)):
                raise MotionRejected(f"planner obstacles: box {b.name!r} has pose {np.round(b.pos, 3).tolist()} and "
                                     f"size {np.round(size, 3).tolist()} m; a finite pose and sizes in (0, 2] m needed")
        poses: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for slot, box in zip(self._mocap, use, strict=False):
            for g in self._object_geoms[slot]:
                if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
                    m.geom_size[g] = 0.5 * np.asarray(box.size, float)
                    m.geom_rbound[g] = float(np.linalg.norm(m.geom_size[g]))
                    m.geom_pos[g] = 0.0
                    m.geom_quat[g] = (1.0, 0.0, 0.0, 0.0)
            poses[slot] = (np.asarray(box.pos, float), np.asarray(box.quat, float))
        self.set_obstacles(poses, set())

    def tcp(self, q: np.ndarray) -> np.ndarray:
        """T_base_tcp at joint angles ``q``."""
        self.cfg.update(q)
        return self.cfg.get_transform_frame_to_world(GRIPPER_PREFIX + "tcp", "site").as_matrix()

    def step(self, q: np.ndarray, T_target: np.ndarray, dt: float, collisions: bool = True) -> np.ndarray:
        """One differential-IK tick from ``q`` towards ``T_target``; returns the next q."""
        self.cfg.update(q)
        self.frame.set_target(mink.SE3.from_matrix(T_target))
        limits = self._limits if collisions else self._limits[:2]
        try:
            v = mink.solve_ik(self.cfg, [self.frame, self.posture], dt, "daqp", damping=1e-6, limits=limits)
        except mink.exceptions.NoSolutionFound:  # the constraints cannot all hold (e.g. already too close)
            return np.asarray(q, float).copy()  # no motion: the caller's path check refuses the plan
        self.cfg.integrate_inplace(v, dt)
        return self.cfg.q.copy()

    def inside(self, q: np.ndarray, depth: float = INSIDE_DEPTH) -> bool:
        """Whether the arm's links or palm at joints ``q`` lie more than ``depth`` (m) inside one
        of the current obstacles: what no contact does, so the obstacle set places something
        where the arm is (moving would drag it along)."""
        return self.clearance(q) < -depth

    def check_start(self, q: np.ndarray) -> None:
        """Refuse (`MotionRejected`) an obstacle set the arm at joints ``q`` is already inside
        (its links or palm penetrate a box): no line could leave it."""
        gap = self.clearance(q)
        if gap < 0.0:
            raise MotionRejected(f"planner obstacles: the arm at its present joints is {-gap * 1000:.0f} mm inside "
                                 "an obstacle box; nothing can be planned around this set")

    def clearance(self, q: np.ndarray) -> float:
        """Smallest distance (m) between the tool/arm geoms and the current obstacles at ``q``
        (negative: penetration), up to the detection distance."""
        self.cfg.update(q)
        m, d = self.model, self.cfg.data
        obstacles = list(self.static_geoms)
        for name in self._present:
            if name not in self._ignore:
                obstacles += self._object_geoms[name]
        best = self.detection_distance
        fromto = np.zeros(6)
        for group_a, group_b in ((self.robot_geoms, obstacles), self.self_pairs):
            for g1 in group_a:
                for g2 in group_b:
                    best = min(best, mujoco.mj_geomDistance(m, d, g1, g2, self.detection_distance, fromto))
        return float(best)

    def solve(self, T_target: np.ndarray, q0: np.ndarray, iters: int = 400, dt: float = 0.02,
              pos_tol: float = 5e-4, rot_tol: float = 0.004, collisions: bool = True) -> IKResult:
        """Iterate `step` to convergence from ``q0``; if that fails, from ``q0`` and from home
        with the last wrist turned by the yaw still missing (a large wrist rotation otherwise
        drags the whole arm round into the cell limits). The reachability check behind move_l /
        move_j_pose."""
        first = self._solve(T_target, q0, iters, dt, pos_tol, rot_tol, collisions)
        if first.ok:
            return first
        for seed in (np.asarray(q0, float), self.home_q):
            T_seed = self.tcp(seed)
            yaw = np.arctan2(T_target[1, 0], T_target[0, 0]) - np.arctan2(T_seed[1, 0], T_seed[0, 0])
            yaw = (yaw + np.pi) % (2 * np.pi) - np.pi
            for sign in (1.0, -1.0):  # the TCP's yaw turns with or against wrist_3 as it points down or up
                turned = seed.copy()
                turned[5] += sign * yaw
                res = self._solve(T_target, turned, iters, dt, pos_tol, rot_tol, collisions)
                if res.ok:
                    return res
        return first

    def _solve(self, T_target: np.ndarray, q0: np.ndarray, iters: int, dt: float, pos_tol: float,
               rot_tol: float, collisions: bool) -> IKResult:
        q = np.asarray(q0, float).copy()
        pe = re = np.inf
        best, since = np.inf, 0
        for k in range(iters):
            q = self.step(q, T_target, dt, collisions)
            T = self.tcp(q)
            pe = float(np.linalg.norm(T[:3, 3] - T_target[:3, 3]))
            re = _angle(T[:3, :3], T_target[:3, :3])
            if pe < pos_tol and re < rot_tol:
                return IKResult(q, True, pe, re, k + 1)
            err = pe + ROT_WEIGHT * re
            if err < (1.0 - STALL_GAIN) * best:
                best, since = err, 0
            else:
                since += 1
                if since >= STALL_ITERS:  # no progress for a while: the pose is out of reach from here
                    return IKResult(q, False, pe, re, k + 1)
        return IKResult(q, False, pe, re, iters)

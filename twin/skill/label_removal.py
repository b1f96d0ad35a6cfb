"""The label removal: a physical removal cut to the part that disturbs the pile.

A full removal (`twin.skill.removal.remove_physical`) rises, crosses the cell, descends, pinches,
lifts 0.2 m, carries the object to the bin and drops it: about 12 s of simulated robot time, of
which only the descent, the pinch and the first centimetres of the lift touch the pile. A label
removal keeps exactly that part, on the twin (ground truth: labels are the twin's measurements,
never a robot-side input):

1. rank the object's pinch candidates from the true boxes as the skill does
   (`twin.skill.grasp_rank.rank_grasps`, the arm's current TCP yaw as reference);
2. for each feasible candidate in rank order: place the arm on the candidate's approach line —
   the joint solution of `twin.robot.ik.ArmIK.solve` for ``T_start = T_grasp − a·z`` with the
   collision limits on; a solution that does not converge or touches an obstacle skips the
   candidate (the full skill would find that pre-grasp unreachable too) — and open the pinch.
   ``a`` is the skill's pre-grasp distance, cut to where the lowest point of the fingers at the
   grasp (`Grasp.fingers`) raised back along the approach lies `START_ABOVE` over the highest
   top within reach: the part of the descent no finger can touch anything in is skipped;
3. run the skill's own descent, pinch and the first `LIFT_MIN` of its lift with its checks
   (`twin.skill.pick.try_pick`, started at the pre-grasp so its transit is empty); a blocked
   descent tries the next candidate (at most ``max_attempts`` that reach the object, as the
   skill). Then the lift goes on at the same speed towards ``top_near + clearance_z − bottom``
   (the object's lowest point above the highest neighbour it could touch on a vertical lift: one
   whose xy bounding rectangle comes within `REACH_MARGIN` of the object's) and stops as soon as
   the object has touched no other object for `CLEAR_RISE` of rise: it has cleared its
   neighbours, nothing more of the removal can move them but what is already moving;
4. a held object is then taken out of the cell (`Scene.delete`), the pile settles exactly as
   after a full removal, and ``D_total``, ``O_d`` and the objects moved beyond 5 cm are measured
   on the same ground-truth centroids (`twin.skill.removal.measure`).

`benchmarks/bench_labels.py` measures how well this agrees with the full removal (success,
O_d, D_total on the same states) and the speed-up.
"""

from __future__ import annotations

import time
from dataclasses import replace

import mujoco
import numpy as np

from twin.geometry.box import Box
from twin.geometry.transforms import quat_to_matrix
from twin.robot.interface import MotionResult
from twin.robot.sim_arm import SimArm
from twin.robot.sim_gripper import SimGripper
from twin.sim.scene import Scene
from twin.skill.grasp import Grasp, top_z
from twin.skill.grasp_rank import rank_grasps
from twin.skill.pick import BLOCKED, PICKED, SKIPPED, try_pick
from twin.skill.removal import KEEP_AWAKE_S, RemovalOutcome, measure
from twin.skill.skill import MAX_SKIPPED, SkillParams, tcp_yaw

LIFT_MIN = 0.03  # m of lift with the skill's own checks (held, rising with the TCP)
CLEAR_RISE = 0.01  # m of rise without a contact with another object: cleared
CHECK_EVERY = 10  # physics steps between contact checks
START_ABOVE = 0.015  # m between the fingers' lowest point and the highest top in reach
PRE_ITERS = 150  # IK iterations per seed for the pre-grasp (converged solutions need < 60)
REACH_MARGIN = 0.02  # m between two xy bounding rectangles: fingers and a swinging object


def xy_bounds(box: Box) -> np.ndarray:
    """``[x_min, y_min, x_max, y_max]`` (m) of the box's eight corners seen from above."""
    R = quat_to_matrix(box.quat)
    reach = np.abs(R[:2, :]) @ (0.5 * np.asarray(box.size, float))
    c = np.asarray(box.pos, float)[:2]
    return np.concatenate([c - reach, c + reach])


def within_reach(a: Box, b: Box, margin: float = REACH_MARGIN) -> bool:
    """Whether ``b``'s xy bounding rectangle comes within ``margin`` of ``a``'s."""
    ra, rb = xy_bounds(a), xy_bounds(b)
    return bool(np.all(ra[:2] - margin < rb[2:]) and np.all(rb[:2] < ra[2:] + margin))


def place_arm(scene: Scene, arm: SimArm, q: np.ndarray) -> None:
    """Put the arm at joints ``q`` (rad) at rest, commanded to stay there."""
    scene.data.qpos[scene.arm_qadr] = q
    scene.data.qvel[scene.arm_dofadr] = 0.0
    scene.data.ctrl[scene.arm_actuators] = q
    arm.stop()
    arm.q_cmd = np.asarray(q, float).copy()
    mujoco.mj_forward(scene.model, scene.data)


def descent_start(g: Grasp, top: float, approach: float) -> float:
    """How far back along the approach (m, at most ``approach``) the descent of ``g`` must start
    for the fingers' lowest point to lie `START_ABOVE` over ``top`` (base z, m)."""
    if not g.fingers or g.approach[2] > -0.2:  # unranked, or too flat an approach to reason on heights
        return approach
    low = min(float(f.centre[2] - np.abs(f.R[2, :]) @ f.half) for f in g.fingers)
    need = (top + START_ABOVE - low) / -float(g.approach[2])
    return float(min(max(need, 0.0), approach))


def touching(scene: Scene, name: str) -> bool:
    """Whether the object's body has a contact with another present object's body."""
    d, m = scene.data, scene.model
    me = scene.body_id(name)
    bodies = {scene.body_id(n) for n in scene.present if n != name}
    for c in d.contact[: d.ncon]:
        b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
        if (b1 == me and b2 in bodies) or (b2 == me and b1 in bodies):
            return True
    return False


def _clear(scene: Scene, arm: SimArm, gripper: SimGripper, name: str, rise: float, speed: float,
           accel: float) -> bool:
    """Lift the held object up to ``rise`` m more, stopping once it has touched no other object
    for `CLEAR_RISE`; whether the gripper still holds it."""
    T = arm.T_base_tcp()
    T[2, 3] += rise
    plan = arm.plan_line(T, speed, accel)
    if isinstance(plan, MotionResult):
        return bool(gripper.status().object_held)  # the top of the reach: as far as it goes
    arm.begin(plan)
    free_from: float | None = None
    for _ in range(int(np.ceil(plan.duration / scene.model.opt.timestep / CHECK_EVERY))):
        scene.step(CHECK_EVERY)
        z = float(scene.pos(name)[2])
        if touching(scene, name):
            free_from = None
        elif free_from is None:
            free_from = z
        elif z - free_from >= CLEAR_RISE:
            break
    arm.hold()
    return bool(gripper.status().object_held)


def label_removal(scene: Scene, arm: SimArm, gripper: SimGripper, name: str, params: SkillParams | None = None,
                  moved_threshold: float = 0.01, settle_s: float = 3.0,
                  candidates: list[Grasp] | None = None) -> RemovalOutcome:
    """Label-remove the present object ``name`` from the scene's current state (see the module
    docstring); the outcome record is the full removal's (`RemovalOutcome`), with ``attempts``
    the candidates that reached the object. The scene is left after the removal: callers
    snapshot before and restore after. ``candidates``: the object's ranked candidates when the
    caller has them already (they depend only on the boxes and the TCP yaw)."""
    p = params or SkillParams()
    scene.check_object(name)
    t_wall, t_sim = time.perf_counter(), scene.time
    box = scene.true_boxes([name])[0]
    others = scene.true_boxes([n for n in scene.present if n != name])
    before = {n: scene.pos(n) for n in scene.present if n != name}
    near = [o for o in others if within_reach(box, o)]
    top_near = max((top_z(o) for o in near), default=p.grasp.table_z)
    bottom = float(box.pos[2]) - (top_z(box) - float(box.pos[2]))
    lift = max(top_near + p.clearance_z - bottom, LIFT_MIN)
    top = max(top_near, top_z(box))
    ranked = candidates if candidates is not None else rank_grasps(box, others, p.grasp,
                                                                   tcp_yaw(arm.actual_tcp_pose()), None, p.weights)
    feasible = [g for g in ranked if g.feasible]
    q_start = arm.actual_q()
    ignored = set(arm.ignore)
    arm.ignore = ignored | {name}
    reason, message, reached, skipped, held = "infeasible", "no pinch grasp", 0, 0, False
    track = lambda: scene.pos(name)  # noqa: E731  (ground truth: the twin labels)
    try:
        arm._update_obstacles()
        for g in feasible:
            if reached >= p.max_attempts or skipped >= MAX_SKIPPED:
                break
            a = descent_start(g, top, p.approach)
            T_pre = g.T_base_tcp.copy()
            T_pre[:3, 3] -= a * g.approach
            sol = arm.ik.solve(T_pre, q_start, iters=PRE_ITERS)
            if not sol.ok or arm.ik.clearance(sol.q) < 0.0:
                skipped += 1
                reason, message = "unreachable", "pre-grasp out of reach or in collision"
                continue
            place_arm(scene, arm, sol.q)
            attempt = try_pick(arm, gripper, g, replace(p, lift=LIFT_MIN, approach=a), track, lambda _: None,
                               -np.inf, bottom)
            if attempt.status == SKIPPED:
                skipped += 1
                reason, message = attempt.reason, attempt.message
                continue
            reached += 1
            reason, message = attempt.reason, attempt.message
            if attempt.status == BLOCKED:
                continue
            held = attempt.status == PICKED
            if held and lift > LIFT_MIN:
                held = _clear(scene, arm, gripper, name, lift - LIFT_MIN, p.approach_speed, p.accel)
                if not held:
                    reason, message = "dropped", "gripper lost the object while clearing the pile"
            break
    finally:
        arm.ignore = ignored
    if held:
        scene.delete(name)
        reason, message = "success", ""
    settled, _ = scene.settle(max_time=settle_s, keep_awake_s=KEEP_AWAKE_S)
    total, moved, far = measure(before, {n: scene.pos(n) for n in scene.present}, moved_threshold, scene.removed)
    out = RemovalOutcome(name, "physical", held, reason, total, len(moved), moved, settled, scene.time - t_sim,
                         time.perf_counter() - t_wall, message, moved_far=far, attempts=reached)
    out.measured += "; label removal: pre-grasp start, lift until clear, no carry"
    return out


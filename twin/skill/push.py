"""A push that opens room for a pinch, planned on boxes and executed on the action interface.

Planning (`plan_push`, pure): the candidates are the object itself and its neighbours within
``reach`` that carry nothing and stand on a face (tilted less than ``max_tilt``: a leaning box
would turn, not slide — `twin.skill.tip` handles those). In a mesh pile, with ``carry_ends``, a
pusher may carry the end of another object whose centre of mass lies beyond its footprint
(`twin.skill.push_space.PushSpace.bears`): that object is held by its other supports and its end
rides along or slides off, as a grasp may lift such an object (`twin.skill.grasp_rank`; chosen on
validation episodes, `results/validation/README.md` run ycb_v4: 21 of 24 reached against 18). For
each near-vertical face of such a box B (outward normal n,
horizontal part normalised), the closed pinch (fingers at request 255, `twin.robot.pinch_model`)
pushes with its TCP z down and its closing axis along the push direction u = −n, on the line
through B's centre of mass, fingertips at the first of ``heights`` (shares of B's height;
mid-height first, which slides a box rather than tipping it) where the fingers fit. It starts
``standoff`` before first contact (`Pusher.reach`): the fingers slant outwards towards the palm,
so what touches is the front of the finger geoms up to B's height
(`twin.robot.pinch_model.lead`), and a mesh object
is touched where its surface samples lie in the finger's path, not at its box's face (a
hammer's box is mostly air; a face with no material in the path is not pushed). It moves
``length`` along u, shoving B by ``length − standoff``; heights that would put the tips below
the table are not tried. (Planned with the whole finger's hull instead, the tips stopped short
of a low box and nothing moved: `tests/test_push_contact.py`.) A push is admissible when the
gripper's finger geoms are free of every box
at the start (it is lowered there from above), the fingers' swept volume meets no box but B, B's
displaced box meets no other box but those it rests on (it slides over them) and, by at most
``nudge`` (a loaded box — with ``carry_ends``, one that carries more than an end — by no more than the grasp
clearance), boxes that carry nothing, and the
end stays in the ``workspace``. Its value is the best
grasp the object then has (`twin.skill.grasp_rank.rank_grasps` on the displaced boxes): the push with
the cheapest feasible grasp is chosen; None when no push makes the object graspable.

Execution (`execute_push`): close the pinch, go above the start, lower onto it with
``move_until_contact`` (contact there: the push is abandoned), shove along u with a guarded
line (``stall_force``: a jammed box stops the arm instead of being crushed), rise again.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

import numpy as np

from twin.errors import UsageError
from twin.geometry.box import Box
from twin.geometry.obb import OBB
from twin.geometry.transforms import T_to_pose, quat_to_matrix
from twin.robot.interface import Arm, Gripper, MotionFailure, MotionResult
from twin.robot.pinch_model import finger_corners, finger_parts, lead, volumes_at
from twin.skill.grasp import GraspParams, up_axis
from twin.skill.grasp_rank import rank_grasps
from twin.skill.mesh_support import surface
from twin.skill.push_space import PushSpace

MAX_LENGTH = 0.15  # m; longer pushes leave the pile region
EXPLORE_COST = 200.0  # value of an exploring push (no grasp predicted after it): after any other move


@dataclass(frozen=True)
class PushParams:
    length: float = 0.04  # m of TCP travel along the push
    standoff: float = 0.008  # m between fingers and face before the push
    heights: tuple[float, ...] = (0.5, 0.8)  # shares of the pushed box's height where the fingertips push
    speed: float = 0.05  # m/s
    reach: float = 0.16  # m, neighbours whose centre is this close may be pushed
    stall_force: float = 40.0  # N, a push meeting this much resistance stops
    nudge: float = 0.015  # m the pushed box may shove an unloaded box it meets
    lift: float = 0.10  # m above the start for the approach
    workspace: tuple[float, float, float, float] = (0.25, 0.80, -0.40, 0.40)  # x_min, x_max, y_min, y_max (m)
    max_tilt: float = np.radians(25.0)  # rad: a box leaning more is tipped, not shoved
    # mesh piles: a pusher, or a neighbour it nudges, may carry the end of another object (whose centre of
    # mass lies beyond its footprint, held by its other supports: it rides along or slides off); False: nothing
    # may rest on either
    carry_ends: bool = True

    def __post_init__(self) -> None:
        if not (np.isfinite(self.length) and self.standoff < self.length <= MAX_LENGTH):
            raise UsageError(f"push length must be in ({self.standoff}, {MAX_LENGTH}] m (the reachable pile "
                             f"region), got {self.length!r}")
        if not (np.isfinite(self.stall_force) and self.stall_force > 0):
            raise UsageError(f"push stall force must be > 0 N, got {self.stall_force!r}")


@dataclass(frozen=True)
class Push:
    pushed: str
    direction: np.ndarray  # (3,) unit, horizontal
    start: np.ndarray  # 4x4 TCP pose at the start of the shove
    length: float
    cost_after: float  # best grasp cost of the object after the push
    shove: float = 0.0  # m the pushed box is expected to move (length − standoff)
    explore: bool = False  # no grasp is predicted after it: it only changes the pile (plan_push)

    @property
    def end(self) -> np.ndarray:
        T = self.start.copy()
        T[:3, 3] += self.length * self.direction
        return T

    def to_json(self) -> dict[str, Any]:
        return {"pushed": self.pushed, "direction": np.round(self.direction, 4).tolist(),
                "start": np.round(T_to_pose(self.start), 4).tolist(), "length_m": self.length,
                "grasp_cost_after": round(self.cost_after, 4), "explore": self.explore}


def _pose(face_point: np.ndarray, u: np.ndarray) -> np.ndarray:
    z = np.array([0.0, 0.0, -1.0])
    T = np.eye(4)
    T[:3, :3] = np.column_stack([u, np.cross(z, u), z])
    T[:3, 3] = face_point
    return T


def plan_push(box: Box, others: list[Box], params: PushParams | None = None,
              grasp: GraspParams | None = None, explore: bool = False,
              refusals: Counter[str] | None = None) -> Push | None:
    """The push that makes ``box`` graspable with the cheapest grasp (module docstring), or None.
    With ``explore`` and no such push: the admissible push of ``box`` itself after which it stands
    farthest from its nearest neighbour (centre to centre) — a push that changes the pile when
    nothing else can, valued `EXPLORE_COST` (the pile is observed and planned again after it).
    ``refusals``, when given, counts why each candidate pusher or push was refused (``loaded``,
    ``leaning``, ``steep_face``, ``path_blocked``, ``workspace``, ``lands_on_neighbour``,
    ``no_grasp_after``) and the admissible ones that make the object graspable (``admissible``)."""
    p, gp = params or PushParams(), grasp or GraspParams()
    pusher = Pusher.closed()
    c0 = np.asarray(box.pos, float)
    pool = [box] + [o for o in others if np.linalg.norm(np.asarray(o.pos)[:2] - c0[:2]) < p.reach]
    everyone = [box, *others]
    space = PushSpace(everyone)  # boxes for cuboids, surface samples for mesh objects
    # it carries nothing (with ``carry_ends``, in a mesh pile: nothing whose centre of mass lies over it), and it
    # stands on a face: a leaning box turns instead of sliding (`twin.skill.tip`)
    def carrying(name: str) -> bool:
        return space.bears(name) if p.carry_ends else space.loaded(name)

    carries = [carrying(b.name) for b in pool]
    free = [b for b, c in zip(pool, carries, strict=True) if not c and _tilt(b) < p.max_tilt]
    if refusals is not None:
        refusals["loaded"] += sum(carries)
        refusals["leaning"] += sum(not c and bool(_tilt(b) >= p.max_tilt) for b, c in zip(pool, carries, strict=True))

    def refuse(why: str) -> None:
        if refusals is not None:
            refusals[why] += 1

    best: Push | None = None
    roomiest: tuple[float, Push] | None = None
    for b in free:
        R = quat_to_matrix(b.quat)
        half = 0.5 * np.asarray(b.size, float)
        up = up_axis(R)
        height = 2 * float(np.sum(half * np.abs(R[2, :])))
        bottom = float(b.pos[2]) - 0.5 * height
        for k in (j for j in range(3) if j != up):
            for s in (1.0, -1.0):
                n = s * R[:, k].copy()
                n[2] = 0.0
                if np.linalg.norm(n) < 0.5:
                    refuse("steep_face")
                    continue
                n /= np.linalg.norm(n)
                u = -n
                # the push line runs through the centre of mass (a hammer pushed at its handle would turn)
                mass = np.asarray(b.pos, float) + (R @ np.asarray(b.com, float) if b.com is not None else 0.0)
                extent = float(np.sum(half * np.abs(R.T @ n)) - (mass - np.asarray(b.pos, float)) @ n)  # to the face
                # TCP z points down: the finger tips are `tip` below the TCP; at first contact the TCP stands
                # `reach` off the line's origin along n (`Pusher.reach`), the start `standoff` further out
                starts = (_pose(np.array([*(mass[:2] + (reach + p.standoff) * n[:2]), z + pusher.tip_z]), u)
                          for z in (bottom + h * height for h in p.heights)
                          if z >= gp.table_z + gp.table_clearance
                          for reach in (pusher.reach(b, mass, n, z, extent, bottom + height),)
                          if reach is not None)
                T = next((S for S in starts if _path_free(pusher.parts, S, u, p.length, b.name, space, gp.clearance)),
                         None)
                if T is None:
                    refuse("path_blocked")
                    continue
                end = T[:3, 3] + p.length * u
                x0, x1, y0, y1 = p.workspace
                if not (x0 <= end[0] <= x1 and y0 <= end[1] <= y1):
                    refuse("workspace")
                    continue
                moved = replace(b, pos=np.asarray(b.pos, float) + (p.length - p.standoff) * u)
                supports = space.supports(b.name)
                rest = [o.name for o in everyone if o.name != b.name and o.name not in supports]
                hit = space.landing(moved, rest)
                loaded = np.array([carrying(n) for n in rest], bool)
                if np.any(hit > p.nudge) or np.any((hit > gp.clearance) & loaded):
                    refuse("lands_on_neighbour")
                    continue
                if explore and b.name == box.name:
                    room = min((float(np.linalg.norm(moved.pos - o.pos)) for o in others), default=1.0)
                    if roomiest is None or room > roomiest[0]:
                        roomiest = (room, Push(b.name, u, T, p.length, EXPLORE_COST, p.length - p.standoff, True))
                target = moved if b.name == box.name else box
                nb = [moved if o.name == b.name else o for o in others]
                ranked = rank_grasps(target, nb, gp)
                refuse("admissible" if ranked and ranked[0].feasible else "no_grasp_after")
                if ranked and ranked[0].feasible and (best is None or ranked[0].cost < best.cost_after):
                    best = Push(b.name, u, T, p.length, ranked[0].cost, p.length - p.standoff)
    return best if best is not None or roomiest is None else roomiest[1]


STEP = 0.005  # m between the heights of `Pusher.front`


@dataclass(frozen=True)
class Pusher:
    """The closed pinch as a pusher along its +x (TCP frame, m): ``parts`` (finger geoms' boxes,
    for the path tests), ``tip_z`` (the tips' z, z down), ``front[k]`` =
    `twin.robot.pinch_model.lead` up to k·`STEP` over the tips, and ``span`` (y_min, y_max), the
    lateral extent of the leading finger A."""

    parts: tuple[OBB, ...]
    tip_z: float
    front: np.ndarray
    span: tuple[float, float]

    @classmethod
    def closed(cls) -> Pusher:
        return _closed()

    def ahead(self, above: np.ndarray | float) -> np.ndarray:
        """`lead` at heights ``above`` (m over the tips), rounded up to the next `STEP` (an upper
        bound: the front only grows with height)."""
        k = np.clip(np.ceil(np.asarray(above, float) / STEP - 1e-9).astype(int), 0, len(self.front) - 1)
        return self.front[k]

    def reach(self, b: Box, through: np.ndarray, n: np.ndarray, z: float, extent: float, top: float) -> float | None:
        """Where the TCP stands at first contact when the pinch, tips at height ``z`` (m), pushes
        ``b`` along −``n`` (horizontal unit) on the line through ``through``: its offset (m) from
        ``through`` along n. A cuboid (``extent``: ``through`` to its face along n; ``top``: its
        highest point) meets the front up to its top; a mesh object, the most outward of its
        surface samples in the finger's path q (lateral offset within ``span``, 0 ≤ h ≤ the
        finger's height above the tips), max (q − through)·n + `ahead`(h), or None when the
        path holds none — a mesh object's box is a loose bound (a hammer's is mostly air)."""
        if b.points is None:
            return extent + float(self.ahead(top - z))
        pts = surface(b) - np.asarray(through, float)
        side = np.array([-n[1], n[0], 0.0])  # TCP y for a push along −n (z down, x = −n)
        across, h = pts @ side, pts[:, 2] + float(through[2]) - z
        hit = (across >= self.span[0]) & (across <= self.span[1]) & (h >= 0.0) & (h <= STEP * (len(self.front) - 1))
        return float(np.max(pts[hit] @ n + self.ahead(h[hit]))) if hit.any() else None


@lru_cache(maxsize=1)
def _closed() -> Pusher:
    corners, parts, tip = finger_corners(255), finger_parts(255), volumes_at(255).tip_z
    height = tip - min(float(c[:, 2].min()) for c in corners)  # tips to the highest finger point
    front = np.array([lead(corners, tip, k * STEP) for k in range(int(np.ceil(height / STEP)) + 1)])
    a = [c for c in corners if float(c[:, 0].mean()) > 0.0]  # finger A's geoms lead along +x
    return Pusher(parts, tip, front, (min(float(c[:, 1].min()) for c in a), max(float(c[:, 1].max()) for c in a)))


def _tilt(b: Box) -> float:
    """Angle (rad) between the box's most vertical axis and the vertical."""
    return float(np.arccos(np.clip(np.max(np.abs(quat_to_matrix(b.quat)[2, :])), 0.0, 1.0)))


def _path_free(fingers: tuple[OBB, ...], T: np.ndarray, u: np.ndarray, length: float, pushed: str,
               space: PushSpace, clearance: float, lift: float = 0.2) -> bool:
    """The fingers (or finger parts; TCP frame) at pose ``T``: their descent from ``lift`` m
    above free of every object, their sweep ``length`` m along ``u`` free of every object but
    ``pushed`` (`PushSpace.meets`: boxes, or mesh objects' surface samples). TCP z is vertical
    (down), so a finger grown along its own z is its descent."""
    R = T[:3, :3]
    grow = np.array([0.0, 0.0, 0.5 * lift])
    sweep, column = [], []
    for f in fingers:
        c = R @ f.centre + T[:3, 3]
        sweep.append(OBB(c + 0.5 * length * u, R, f.half + np.array([0.5 * length, 0.0, 0.0]) + clearance))
        column.append(OBB(c + grow, R, f.half + grow + clearance))
    return not space.meets(column) and not space.meets(sweep, skip=pushed)


def apply_push(push: Push, box: Box, others: list[Box], shoved: float | None = None) -> tuple[Box, list[Box]]:
    """Dead reckoning: the boxes after ``push``, the pushed one moved by ``shoved`` (m; default
    the planned shove)."""
    shift = (push.shove if shoved is None else shoved) * push.direction

    def moved(b: Box) -> Box:
        return replace(b, pos=np.asarray(b.pos, float) + shift) if b.name == push.pushed else b

    return moved(box), [moved(o) for o in others]


def execute_push(arm: Arm, gripper: Gripper, push: Push, p: Any) -> tuple[MotionResult, float]:
    """Run ``push`` with `twin.skill.skill.SkillParams` ``p`` (its ``push`` params); see the module.
    Returns the result and how far the box was shoved (m: the TCP's travel along the push
    beyond the standoff)."""
    pp: PushParams = p.push
    gripper.move(255, 255, p.close_force, wait=True)
    above = push.start.copy()
    above[2, 3] += pp.lift
    now = np.asarray(arm.actual_tcp_pose(), float)
    if now[2] < above[2, 3] - 1e-3:
        res = arm.move_l([now[0], now[1], above[2, 3], *now[3:]], p.speed, p.accel)
        if not res.ok:
            return res, 0.0
    res = arm.move_l(T_to_pose(above), p.speed, p.accel)
    move_j_pose = getattr(arm, "move_j_pose", None)
    if not res.ok and move_j_pose is not None:
        res = move_j_pose(T_to_pose(above))
    if not res.ok:
        return res, 0.0
    res = arm.move_until_contact(T_to_pose(push.start), p.approach_speed, p.accel, p.contact_force)
    if not res.ok or res.contact:
        arm.move_l(T_to_pose(above), p.speed, p.accel)
        return MotionResult.failed(res.failure or MotionFailure.COLLISION, f"push start blocked: {res.message}"), 0.0
    res = arm.move_until_contact(T_to_pose(push.end), pp.speed, p.accel, pp.stall_force)
    if res.guarded is not None:  # the shove ended (arrived, stalled on the box, held up): as far as it went
        res = MotionResult(True, None, res.duration_s, res.message, res.guarded)
    end = np.asarray(arm.actual_tcp_pose(), float)
    shoved = max(float((end[:3] - push.start[:3, 3]) @ push.direction) - pp.standoff, 0.0)
    end_above = end.copy()
    end_above[2] += pp.lift
    back = arm.move_l(end_above, p.speed, p.accel)
    if not res.ok:
        return res, shoved
    if not back.ok:
        return back, shoved
    return res, shoved


"""Tip a leaning or edge-standing box onto a stable face: a push above its centre of mass.

Planning (`plan_tip`, pure, on boxes in the base frame, m). A box B *leans* when its most
vertical axis is more than ``min_tilt`` off vertical (a box on an edge, or propped on a
neighbour at 40–50°). Each of its six faces, outward normal n, is a landing face: turning B
about the horizontal axis e = ẑ × u, u = n_h/|n_h| (n's horizontal part), by φ = ∠(n, −ẑ)
brings n to −ẑ. So the top is pushed along u, about the pivot p — B's lowest corner farthest
along u (the edge it rolls over; a COM already beyond p along u by more than ``balance`` means B
is propped on that side, and u would push it into its prop: not tried; within it, B stands
balanced on its edge and either side will do) — and the predicted pose is

    R' = Rot(e, φ) R,   c' = p + Rot(e, φ)(c − p),   lifted so its lowest point is at the
    pivot's height (it lands on what the pivot stood on), then raised onto any box it meets,

admissible when φ ≤ ``max_turn``, nothing rests on B, the raise is at most ``max_raise`` and
the landed box meets no other box but those B stood on (or nudges an unloaded one by at most
``nudge``). The fingers (closed pinch, TCP z down) push where B turns rather than slides: above
its centre of mass, on a face turned towards them and open from above (`_contacts`), the tips
starting ``standoff`` before that point (the distal phalanges make the contact,
`twin.robot.pinch_model.tip_lead`). The COM passes over the pivot after a turn
ψ = atan2(−u·(c − p), ẑ·(c − p)); the push goes r·(ψ + ``overshoot``) past contact (r: the
contact's lever about e through p), clamped to [``min_length``, ``max_length``]. Every finger
part (`twin.robot.pinch_model.finger_parts`) must descend free of every box and sweep only B.

Candidates are B = the object itself and unloaded leaning neighbours within ``reach``, cuboids
and box-like meshes only (`twin.skill.mesh_support.box_like`: another mesh object's box says
little about how it would turn); the value
of a tip is the object's best grasp after it (`twin.skill.grasp_rank.rank_grasps` on the
predicted boxes) plus 0.1·φ, and the cheapest wins. A tip of the object itself that leaves it
flat (tilt below ``min_tilt``) but not yet graspable is kept, ranked after every tip that leads
to a grasp (the skill observes again and re-plans).

Execution runs the tip as a push (`twin.skill.push.execute_push`: lowered onto its start with a
guarded move, shoved with a guarded line that stops at ``stall_force``).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from twin.errors import UsageError
from twin.geometry.box import Box
from twin.geometry.obb import OBB, box_obb, retreat, stack
from twin.geometry.transforms import matrix_to_quat, quat_to_matrix, rotvec_to_matrix
from twin.robot.interface import Arm, Gripper, MotionResult
from twin.robot.pinch_model import finger_parts, tip_lead, volumes_at
from twin.skill.grasp import GraspParams
from twin.skill.grasp_rank import rank_grasps
from twin.skill.mesh_support import box_like
from twin.skill.push import Push, PushParams, _path_free, _pose, _tilt, execute_push
from twin.skill.push_space import PushSpace

Z = np.array([0.0, 0.0, 1.0])
SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
NOT_GRASPABLE_COST = 100.0  # rank of a tip that only lays the object flat (re-planned after)


@dataclass(frozen=True)
class TipParams:
    min_tilt: float = np.radians(25.0)  # rad: a box leaning more than this may be tipped
    balance: float = np.radians(5.0)  # rad: a COM this little past the edge is balanced on it (an edge-standing box)
    max_turn: float = np.radians(75.0)  # rad: the largest turn onto a landing face
    face_cos: float = 0.5  # a pushed face turns at most 60° away from the push
    edge: float = 0.008  # m, contacts at least this far below the box's top
    lateral: float = 0.025  # m, contacts at most this far from the COM across the push
    contacts: int = 3  # contact points tried per landing face (highest first)
    standoff: float = 0.008  # m between finger tips and face before the push
    overshoot: float = np.radians(15.0)  # rad turned past the tipping point
    min_length: float = 0.03  # m of finger travel after contact, at least
    max_length: float = 0.10  # m, at most
    speed: float = 0.05  # m/s
    stall_force: float = 40.0  # N, a tip meeting this much resistance stops
    reach: float = 0.16  # m, leaning neighbours this close (centre to centre, horizontally) may be tipped
    nudge: float = 0.015  # m the landing box may overlap an unloaded box
    max_raise: float = 0.06  # m: a landing pose that meets a box is raised onto it by at most this
    lift: float = 0.10  # m above the start for the approach
    workspace: tuple[float, float, float, float] = (0.25, 0.80, -0.40, 0.40)  # x_min, x_max, y_min, y_max (m)

    def __post_init__(self) -> None:
        if not 0.0 < self.min_tilt < self.max_turn <= np.pi / 2:
            raise UsageError(f"tip angles must satisfy 0 < min_tilt < max_turn <= 90 deg, got "
                             f"{np.degrees(self.min_tilt):.1f}, {np.degrees(self.max_turn):.1f}")
        if not 0.0 < self.min_length <= self.max_length <= 0.15:
            raise UsageError(f"tip lengths must satisfy 0 < min <= max <= 0.15 m, got {self.min_length}, "
                             f"{self.max_length}")


@dataclass(frozen=True)
class Tip:
    """A planned tip: the push that carries it out and the box it should leave behind."""

    push: Push
    turn: float  # rad, predicted turn onto the landing face
    landed: Box  # the tipped box's predicted pose
    graspable: bool  # the object has a feasible grasp after the predicted tip

    def to_json(self) -> dict[str, Any]:
        return self.push.to_json() | {"kind": "tip", "turn_deg": round(float(np.degrees(self.turn)), 1),
                                      "graspable_after": self.graspable}


def tilt(box: Box) -> float:
    """Angle (rad) between the box's most vertical axis and the vertical."""
    return _tilt(box)


def corners(box: Box) -> np.ndarray:
    """The 8 corners (8, 3) of ``box`` in the base frame."""
    R = quat_to_matrix(box.quat)
    return np.asarray(box.pos, float) + (SIGNS * 0.5 * np.asarray(box.size, float)) @ R.T


def landing(box: Box, n: np.ndarray, table_z: float) -> tuple[Box, np.ndarray, float] | None:
    """The pose after turning ``box`` onto the face with outward normal ``n`` (module
    docstring): (box, push direction u, turn φ), or None for a face that already points down."""
    n_h = n - (n @ Z) * Z
    if np.linalg.norm(n_h) < 1e-3:
        return None
    u = n_h / np.linalg.norm(n_h)
    phi = float(np.arccos(np.clip(-n @ Z, -1.0, 1.0)))
    c, cs = np.asarray(box.pos, float), corners(box)
    low = cs[cs[:, 2] <= cs[:, 2].min() + 0.01]
    pivot = low[int(np.argmax(low @ u))]
    Q = rotvec_to_matrix(phi * np.cross(Z, u))
    R2 = Q @ quat_to_matrix(box.quat)
    c2 = pivot + Q @ (c - pivot)
    moved = replace(box, pos=c2, quat=matrix_to_quat(R2))
    c2 = c2 + (max(float(pivot[2]), table_z) - corners(moved)[:, 2].min()) * Z
    return replace(moved, pos=c2), u, phi


def _contacts(b: Box, u: np.ndarray, p: TipParams) -> list[np.ndarray]:
    """Points where the finger tips can push ``b`` along ``u``: on faces that face the finger
    (outward normal n with n·(−u) ≥ ``face_cos``) and are no underside (n_z ≥ −0.05, so nothing
    of ``b`` hangs over the descending fingers), on a 3 × 3 grid at ±60 % of the face, above the
    centre of mass and ``edge`` below the top, within ``lateral`` of the COM across u (a push
    off the COM's line would turn the box about the vertical)."""
    R = quat_to_matrix(b.quat)
    half, c = 0.5 * np.asarray(b.size, float), np.asarray(b.pos, float)
    top = float(corners(b)[:, 2].max())
    across = np.cross(Z, u)
    out = []
    for k in range(3):
        for s in (1.0, -1.0):
            n = s * R[:, k]
            if n @ -u < p.face_cos or n[2] < -0.05:
                continue
            i, j = (m for m in range(3) if m != k)
            for a in (-0.6, 0.0, 0.6):
                for w in (-0.6, 0.0, 0.6):
                    q = c + half[k] * n + a * half[i] * R[:, i] + w * half[j] * R[:, j]
                    if c[2] + 0.005 <= q[2] <= top - p.edge and abs((q - c) @ across) <= p.lateral:
                        out.append(q)
    return sorted(out, key=lambda q: -float(q[2]))  # highest first: the longest lever


def _candidates(b: Box, p: TipParams, table_z: float, refuse: Callable[[str], None] = lambda why: None
                ) -> list[tuple[Box, np.ndarray, float, np.ndarray, float]]:
    """(landed box, u, turn, finger-tip contact point, push length) for every landing face and
    contact point of ``b``; ``refuse`` is told why a landing face has none (``turn``: beyond
    [min_tilt, max_turn], ``propped``, ``no_contact``)."""
    out = []
    R = quat_to_matrix(b.quat)
    c, cs = np.asarray(b.pos, float), corners(b)
    for k in range(3):
        for s in (1.0, -1.0):
            land = landing(b, s * R[:, k], table_z)
            if land is None:
                continue
            if not p.min_tilt <= land[2] <= p.max_turn:
                refuse("turn")
                continue
            landed, u, phi = land
            low = cs[cs[:, 2] <= cs[:, 2].min() + 0.01]
            pivot = low[int(np.argmax(low @ u))]
            arm_c = c - pivot
            psi = float(np.arctan2(-(u @ arm_c), arm_c @ Z))
            if psi < -p.balance:  # the COM is well past that edge already: something props it there
                refuse("propped")
                continue
            psi = max(psi, 0.0)
            contacts = _contacts(b, u, p)[: p.contacts]
            if not contacts:
                refuse("no_contact")
            for contact in contacts:
                lever = float(np.linalg.norm(np.cross(np.cross(Z, u), contact - pivot)))
                length = float(np.clip(lever * (psi + p.overshoot), p.min_length, p.max_length))
                out.append((landed, u, phi, contact, length))
    return out


def _on_top(landed: Box, obstacles: list[OBB], max_raise: float) -> Box | None:
    """``landed`` raised along +z until it clears ``obstacles`` (it comes to rest on them), or
    None when that takes more than ``max_raise`` m."""
    me = stack([box_obb(landed)])
    up = float(np.max(retreat(me, stack(obstacles), Z)[0], initial=0.0))
    if up > max_raise:
        return None
    return replace(landed, pos=np.asarray(landed.pos, float) + up * Z) if up > 0 else landed


def plan_tip(box: Box, others: list[Box], params: TipParams | None = None,
             grasp: GraspParams | None = None, refusals: Counter[str] | None = None) -> Tip | None:
    """The tip after which ``box`` is cheapest to grasp (module docstring), or None.
    ``refusals``, when given, counts why candidates were refused: leaning objects left out of
    the pool (``loaded``, ``not_box_like``), landing faces (see `_candidates`) and candidate
    pushes (``raise``, ``lands_on_neighbour``, ``table``, ``workspace``, ``path_blocked``,
    ``no_grasp_after``)."""

    def refuse(why: str) -> None:
        if refusals is not None:
            refusals[why] += 1

    p, gp = params or TipParams(), grasp or GraspParams()
    vol, parts = volumes_at(255), finger_parts(255)
    lead = tip_lead(255)  # front of the closed pinch's tips along +x: they make the contact
    c0 = np.asarray(box.pos, float)
    everyone = [box, *others]
    space = PushSpace(everyone)  # boxes for cuboids, surface samples for mesh objects
    near = [b for b in everyone if (b is box or np.linalg.norm(np.asarray(b.pos)[:2] - c0[:2]) < p.reach)
            and tilt(b) >= p.min_tilt]
    pool = []
    for b in near:
        if space.loaded(b.name):
            refuse("loaded")
        elif not box_like(b):
            refuse("not_box_like")
        else:
            pool.append(b)
    obbs = space.obbs
    best: tuple[float, Tip] | None = None
    for b in pool:
        supports = space.supports(b.name)
        rest = [o for o in everyone if o.name != b.name and o.name not in supports]
        loaded = np.array([space.loaded(o.name) for o in rest], bool)
        for landed, u, phi, contact, length in _candidates(b, p, gp.table_z, refuse):
            if rest:
                raised = _on_top(landed, [obbs[o.name] for o in rest], p.max_raise)
                if raised is None:
                    refuse("raise")
                    continue
                landed = raised
                hit = space.landing(landed, [o.name for o in rest])
                if np.any(hit > p.nudge) or np.any((hit > gp.clearance) & loaded):
                    refuse("lands_on_neighbour")
                    continue
            tips = contact - (p.standoff + lead) * u
            if tips[2] < gp.table_z + gp.table_clearance:
                refuse("table")
                continue
            T = _pose(np.array([*tips[:2], tips[2] + vol.tip_z]), u)
            travel = length + p.standoff
            end = T[:3, 3] + travel * u
            x0, x1, y0, y1 = p.workspace
            if not (x0 <= end[0] <= x1 and y0 <= end[1] <= y1):
                refuse("workspace")
                continue
            if not _path_free(parts, T, u, travel, b.name, space, gp.clearance, p.lift):
                refuse("path_blocked")
                continue
            target = landed if b.name == box.name else box
            nb = [landed if o.name == b.name else o for o in others]
            ranked = rank_grasps(target, nb, gp)
            graspable = bool(ranked and ranked[0].feasible)
            if graspable:
                cost = ranked[0].cost
            elif b.name == box.name and tilt(landed) < p.min_tilt:
                cost = NOT_GRASPABLE_COST + phi
            else:
                refuse("no_grasp_after")
                continue
            cost += 0.1 * phi  # gentler turns first
            if best is None or cost < best[0]:
                push = Push(b.name, u, T, travel, float(cost), length)
                best = (cost, Tip(push, phi, landed, graspable))
    return best[1] if best is not None else None


def tip_push_params(p: TipParams, base: PushParams | None) -> PushParams:
    """The push parameters `execute_push` runs a tip with."""
    b = base or PushParams()
    return replace(b, length=min(p.max_length + p.standoff, 0.15), standoff=p.standoff, speed=p.speed,
                   stall_force=p.stall_force, lift=p.lift)


def execute_tip(arm: Arm, gripper: Gripper, tip: Tip, p: Any, tp: TipParams) -> tuple[MotionResult, float]:
    """Run ``tip`` as a push with `twin.skill.skill.SkillParams` ``p``; returns the result and
    how far the fingers pushed past contact (m)."""
    return execute_push(arm, gripper, tip.push, replace(p, push=tip_push_params(tp, p.push)))

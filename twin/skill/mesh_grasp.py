"""Pinch candidates planned on an object's own geometry: its surface points and normals.

Input: a `Box` with ``points`` (P, 3), optionally ``normals`` (P, 3) and ``com`` (3,), all in the
box frame (`twin.sim.mesh_surface` for a YCB mesh). Frames as in `twin.skill.grasp`: the grasp is
the TCP pose at the pinch, z the approach (into the object), x the closing axis (finger A on +x),
y = z × x; base frame, m.

**Closing axes x**: the box's axes (the object's principal directions: its tight box) and the
``normal_axes`` directions along which most surface normals point (n·d ≥ cos 15°, either sign:
where flat faces oppose each other), each with both signs, kept within ``max_tilt`` of horizontal.
**Approach axes z ⟂ x**: world down projected on the plane ⟂ x (the most vertical), the object's
own axes projected there (a tilted object is approached along its own axes), and the first one
turned about x by ``mesh_tilts``; at most ``max_tilt`` from vertical.

For each frame the points are taken in its coordinates (a, b, h) = (x·p, y·p, z·p) about the box
centre, and the object is cut every ``mesh_slice_step`` along b within ``max_lever`` of the COM. At
slice s the pad footprint is |b − s| ≤ ``pad_half_width``; the pad centre goes ``depth`` past the
first material along z in that footprint (h_top) — for each of ``mesh_depths``, and of
``deep_depths`` too where the object is taller than ``tall`` along z (an upright bottle, whose
cap is too narrow for B and C) — at most half the footprint's thickness, and
never so deep that the fingers would reach into the table (the pose moves back along z until
their lowest corner clears it; for a flat object the pad then sits partly above it: at least
``pad_overlap`` of the pad must reach past h_top). Closing, finger A meets the outermost
material c_A = max a over its width (``finger_width_a``) from h_top down to the pad's lower edge,
fingers B + C the innermost c_B = min a over theirs (``finger_width_bc``): the width c_A − c_B
must lie in [``min_width``, ``max_width``]. The fingers must close **on material**: within the pad
rectangle (|b − s| ≤ pad half width, |h − h_g| ≤ ``pad_height``/2) points lie within ``contact_tol``
of c_A and of c_B; and the pinch is **antipodal**: the mean normal of each pad's contact points
(n_A; n_B, n_C) lies inside the friction cone (atan 0.6 = 31°) about the closing direction,
n_A·x ≥ cos ``cone``, −n_B·x ≥ cos ``cone``, −n_C·x ≥ cos ``cone``. Each grasp records its
``contact`` — the smallest share of a pad's rectangle (4 mm cells) holding contact points — and
its ``lever``, the arm of gravity about the
closing axis, |x·((c_m − p_g) × ẑ)| (c_m the COM, p_g the pinch point): a pinch resists little
torque about its closing axis, so levers beyond ``max_lever`` are dropped.

Per frame the ``per_frame`` best slices by a pre-score (lever, tilt, contact, depth) are kept,
overall the ``max_candidates`` best; `twin.skill.grasp_rank` then ranks them against the pile
with the same finger volumes, clearance scoring, guarded descent and prediction as cuboids.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import replace

import numpy as np

from twin.geometry.box import Box
from twin.geometry.transforms import quat_to_matrix, rotvec_to_matrix
from twin.robot.pinch_model import finger_spans, pad_spans, volumes_for_gap
from twin.skill.grasp import Z_DOWN, Grasp, GraspParams

CELL = 0.004  # m, pad-area cells for the contact share


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def closing_axes(R: np.ndarray, normals: np.ndarray | None, p: GraspParams) -> list[np.ndarray]:
    """Unit closing axes (base frame, one sign each): the box axes and the densest normal
    directions, at most ``max_tilt`` from horizontal."""
    axes = [R[:, k].copy() for k in range(3)]
    if normals is not None and len(normals):
        golden = np.pi * (3.0 - np.sqrt(5.0))
        k = np.arange(64)
        zc = 1.0 - (k + 0.5) / 64  # upper hemisphere: a direction and its opposite are one axis
        r = np.sqrt(1 - zc ** 2)
        dirs = np.column_stack([r * np.cos(golden * k), r * np.sin(golden * k), zc])
        score = (np.abs(normals @ dirs.T) >= np.cos(np.radians(15.0))).sum(axis=0)
        for d in dirs[np.argsort(-score, kind="stable")]:
            if len(axes) >= 3 + p.normal_axes:
                break
            if all(abs(float(d @ a)) < np.cos(np.radians(20.0)) for a in axes):
                axes.append(d)
    return [a for a in axes if abs(float(a[2])) <= np.sin(p.max_tilt) + 1e-9]


def approaches(x: np.ndarray, R: np.ndarray, p: GraspParams) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Approach axes z ⟂ ``x`` pointing down within ``max_tilt`` of vertical (module docstring):
    (world down projected and the object's own axes, the first turned by ``mesh_tilts``)."""
    z0 = _unit(Z_DOWN - (Z_DOWN @ x) * x)
    own = [z0]
    for k in range(3):
        v = R[:, k] - (R[:, k] @ x) * x
        if np.linalg.norm(v) > 0.5:
            v = _unit(v)
            own.append(v if v @ Z_DOWN > 0 else -v)
    keep: list[np.ndarray] = []
    for z in [*own, *(rotvec_to_matrix(t * x) @ z0 for t in p.mesh_tilts)]:
        fresh = all(z @ k < np.cos(np.radians(5)) for k in keep)
        if fresh and np.arccos(np.clip(z @ Z_DOWN, -1.0, 1.0)) <= p.max_tilt + 1e-6:
            keep.append(z)
    n_own = sum(any(np.allclose(z, o) for o in own) for z in keep)
    return keep[:n_own], keep[n_own:]


def _share(b: np.ndarray, h: np.ndarray, s: float, hg: float, half: float, p: GraspParams) -> float:
    """Share of a pad rectangle (centred at b = ``s``, h = ``hg``; ``half`` wide either side,
    ``pad_height`` tall) whose CELL × CELL cells hold at least one of the points (b, h)."""
    nb = max(1, round(2 * half / CELL))
    nh = max(1, round(p.pad_height / CELL))
    i = np.clip(((b - s + half) / CELL).astype(int), 0, nb - 1)
    j = np.clip(((h - hg + 0.5 * p.pad_height) / CELL).astype(int), 0, nh - 1)
    return len(np.unique(i * nh + j)) / (nb * nh)


Triple = tuple[np.ndarray, np.ndarray, np.ndarray]


def _table_gap(T: np.ndarray, open_gap: float, p: GraspParams) -> float:
    """How far (m) the lowest corner of the fingers at pose ``T`` (pre-opened to ``open_gap``)
    is below ``table_clearance`` over the table (0 when above): the ranking's table test."""
    vol = volumes_for_gap(min(open_gap, 0.1247))
    R = T[:3, :3]
    low = min(float((R @ f.centre)[2] + T[2, 3] - np.abs(R[2, :]) @ f.half) for f in vol.fingers)
    return max(p.table_z + p.table_clearance - low, 0.0)


def _sides(coords: Triple, s: float, hg: float, p: GraspParams) -> tuple[float, float, float] | None:
    """(c_A, c_B, c_C): the outermost material each finger meets closing at slice ``s`` with the
    pad centre at ``hg`` (A the largest a over its span, B and C the smallest over theirs), or
    None when a finger's span holds no material."""
    a, b, h = coords
    column = h <= hg + 0.5 * p.pad_height
    dy = b - s
    reach = [column & (dy >= lo - p.clearance) & (dy <= hi + p.clearance) for lo, hi in finger_spans()]
    if not all(r.any() for r in reach):
        return None
    return float(a[reach[0]].max()), float(a[reach[1]].min()), float(a[reach[2]].min())


def _slice(frame: Triple, P: np.ndarray, normals: np.ndarray | None, idx: np.ndarray, com: np.ndarray, s: float,
           box: Box, p: GraspParams) -> list[Grasp]:
    """The pinches at slice ``s`` for each of ``mesh_depths`` in ``frame`` (x, y, z) for the
    points ``P`` (offsets from the box centre, base frame; ``idx``: those within reach of the
    fingers at that slice) (module docstring). B and C close together, so when the material under
    them is skewed (c_B ≠ c_C) the frame is turned about z by θ = atan2(−(c_B − c_C), y_B − y_C)
    (y_B, y_C: the centres of their spans), which lines it up with that side; a pose whose fingers
    would reach into the table is moved back along the approach and planned again there (once)."""
    out: list[Grasp] = []
    sub0, nsub0 = P[idx], normals[idx] if normals is not None else None
    coords0 = (sub0 @ frame[0], sub0 @ frame[1], sub0 @ frame[2])
    foot0 = np.abs(coords0[1] - s) <= p.pad_half_width
    if foot0.sum() < 3:
        return out
    tall = float(np.ptp(coords0[2][foot0])) > p.tall  # a tall object: its narrow top (a cap) may not do
    for depth in (*p.mesh_depths, *(p.deep_depths if tall else ())):
        x, y, z = frame
        coords, nsub = coords0, nsub0
        foot = np.abs(coords[1] - s) <= p.pad_half_width
        if foot.sum() < 3:
            return out
        h = coords[2]
        h_top, h_bot = float(h[foot].min()), float(h[foot].max())
        hg = h_top + min(depth, 0.5 * (h_bot - h_top))
        sides = _sides(coords, s, hg, p)
        if sides is not None and abs(sides[1] - sides[2]) > p.contact_tol:
            (lo_b, hi_b), (lo_c, hi_c) = finger_spans()[1:]
            theta = float(np.arctan2(-(sides[1] - sides[2]), 0.5 * (lo_b + hi_b) - 0.5 * (lo_c + hi_c)))
            if abs(theta) > np.radians(30.0):
                continue
            x = np.cos(theta) * x + np.sin(theta) * y
            y = np.cross(z, x)
            near = np.flatnonzero(np.abs(P @ y - s) <= reach_b() + p.clearance)
            sub, nsub = P[near], normals[near] if normals is not None else None
            coords = (sub @ x, sub @ y, sub @ z)
            foot = np.abs(coords[1] - s) <= p.pad_half_width
            if foot.sum() < 3:
                continue
        g = _at((x, y, z), coords, nsub, com, s, hg, h_top, foot, box, p)
        if g is not None and z[2] < -1e-6 and (sink := _table_gap(g.T_base_tcp, g.open_gap, p)) > 0.0:
            g = _at((x, y, z), coords, nsub, com, s, hg - sink / -z[2] - 1e-4, h_top, foot, box, p)
        if g is not None:
            out.append(g)
    return out


def reach_b() -> float:
    """How far (m) from the slice along y the fingers reach: the outer edge of B's and C's spans."""
    return max(abs(v) for span in finger_spans() for v in span)


def _at(frame: Triple, coords: Triple, normals: np.ndarray | None, com: np.ndarray, s: float, hg: float,
        h_top: float, foot: np.ndarray, box: Box, p: GraspParams) -> Grasp | None:
    """The pinch with its pad centre at ``hg`` along the approach (module docstring), or None."""
    x, y, z = frame
    a, b, h = coords
    c = np.asarray(box.pos, float)
    if hg + 0.5 * p.pad_height - h_top < p.pad_overlap:
        return None  # the pad would not reach far enough onto the object
    sides = _sides(coords, s, hg, p)
    if sides is None:
        return None
    c_a, c_b = sides[0], min(sides[1:])
    width = c_a - c_b
    if not p.min_width <= width <= p.max_width or max(sides[1:]) - c_b > p.contact_tol:
        return None  # too wide, or B and C (closing together) would not both touch
    pads, dy = pad_spans(), b - s
    band = np.abs(h - hg) <= 0.5 * p.pad_height
    on = [band & (dy >= lo) & (dy <= hi) & (a >= c_a - p.contact_tol if k == 0 else a <= c_b + p.contact_tol)
          for k, (lo, hi) in enumerate(pads)]
    if not all(o.any() for o in on):
        return None  # a finger would close on air (or on material above its pad)
    if normals is not None:
        means = [normals[o].mean(axis=0) for o in on]  # each pad's contact normal, inside the friction cone
        if any(s * float(n @ x) < np.cos(p.cone) * float(np.linalg.norm(n))
               for s, n in zip((1.0, -1.0, -1.0), means, strict=True)):
            return None
    contact = min(_share(b[o] - (lo + hi) / 2 - s, h[o], 0.0, hg, 0.5 * (hi - lo), p)
                  for o, (lo, hi) in zip(on, pads, strict=True))
    pinch = 0.5 * (c_a + c_b) * x + s * y + hg * z  # offset from the box centre
    d = com - pinch
    lever = abs(float(x[0] * d[1] - x[1] * d[0]))  # x · (d × ẑ)
    if lever > p.max_lever:
        return None
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = c + pinch
    R = quat_to_matrix(box.quat)
    axis = int(np.argmax(np.abs(R.T @ x)))
    top = float(c[2] + (a * x[2] + b * y[2] + h * z[2]).max())
    tilt = float(np.arccos(np.clip(z @ Z_DOWN, -1.0, 1.0)))
    return Grasp(T, width, axis, top, width + 2 * p.open_margin, hg - h_top, tilt, float(s - com @ y), shaped=True,
                 lever=lever, contact=contact)


def replan(box: Box, T: np.ndarray, p: GraspParams) -> Grasp | None:
    """The mesh pinch whose frame and slice are those of pose ``T`` (4×4, base frame) and whose
    pad centre is where ``T`` puts it — e.g. after the ranking moved a candidate back along its
    approach to clear a neighbour — or None when the pads no longer close on material there."""
    assert box.points is not None
    R = quat_to_matrix(box.quat)
    c = np.asarray(box.pos, float)
    P = np.asarray(box.points, float) @ R.T
    N = np.asarray(box.normals, float) @ R.T if box.normals is not None else None
    com = R @ np.asarray(box.com, float) if box.com is not None else P.mean(axis=0)
    x, y, z = T[:3, 0], T[:3, 1], T[:3, 2]
    coords = (P @ x, P @ y, P @ z)
    s, hg = float((T[:3, 3] - c) @ y), float((T[:3, 3] - c) @ z)
    foot = np.abs(coords[1] - s) <= p.pad_half_width
    if foot.sum() < 3:
        return None
    return _at((x, y, z), coords, N, com, s, hg, float(coords[2][foot].min()), foot, box, p)


def _prescore(g: Grasp, p: GraspParams) -> float:
    return g.lever / p.max_lever + 0.5 * g.tilt / p.max_tilt + 0.5 * (1.0 - g.contact) - 0.2 * g.depth / p.depth


def _spread(found: list[Grasp], y: np.ndarray, c: np.ndarray, p: GraspParams) -> list[Grasp]:
    """Up to ``per_frame`` of ``found``, best pre-score first, at slices at least ``spread`` m
    apart (neighbours that block one slice often leave another free), then the next best."""
    ranked = sorted(found, key=lambda g: _prescore(g, p))
    kept: list[Grasp] = []
    for g in ranked:
        s = float((g.T_base_tcp[:3, 3] - c) @ y)
        if len(kept) < p.per_frame and all(abs(s - float((k.T_base_tcp[:3, 3] - c) @ y)) >= p.spread for k in kept):
            kept.append(g)
    return kept


CACHED = 256  # objects whose candidates `mesh_candidates` keeps (most of a pile does not move between removals)
_cache: OrderedDict[tuple, list[Grasp]] = OrderedDict()


def mesh_candidates(box: Box, params: GraspParams) -> list[Grasp]:
    """Pinch candidates on the points of ``box`` (module docstring), unranked: fresh copies (the
    ranking writes into them) of those planned for the same box, pose and parameters before.
    The candidates depend on nothing else, so an object that did not move between two offers is
    not planned again, whatever moved around it."""
    assert box.points is not None
    digest = hashlib.blake2b(digest_size=16)  # of the exact pose, size and shape: 16 bytes, not the samples
    for v in (box.pos, box.quat, box.size, box.points, () if box.normals is None else box.normals,
              () if box.com is None else box.com):
        digest.update(np.ascontiguousarray(v, float).tobytes())
    key = (digest.digest(), params)
    if key not in _cache:
        _cache[key] = _plan(box, params)
        if len(_cache) > CACHED:
            _cache.popitem(last=False)
    _cache.move_to_end(key)
    return [replace(g, T_base_tcp=g.T_base_tcp.copy(), pushes=dict(g.pushes)) for g in _cache[key]]


def _plan(box: Box, params: GraspParams) -> list[Grasp]:
    assert box.points is not None
    p = params
    R = quat_to_matrix(box.quat)
    P = np.asarray(box.points, float) @ R.T  # offsets from the box centre, base frame
    N = np.asarray(box.normals, float) @ R.T if box.normals is not None else None
    com = R @ np.asarray(box.com, float) if box.com is not None else P.mean(axis=0)
    out: list[Grasp] = []
    w = reach_b() + p.clearance
    for ax in closing_axes(R, N, p):
        for x in (ax, -ax):
            own, tilted = approaches(x, R, p)
            best_s: list[float] = []
            for k, z in enumerate([*own, *tilted]):
                y = np.cross(z, x)
                b = P @ y
                order = np.argsort(b, kind="stable")
                b_sorted = b[order]
                lo = max(float(b.min()) + 0.5 * p.pad_half_width, float(com @ y) - p.max_lever)
                hi = min(float(b.max()) - 0.5 * p.pad_half_width, float(com @ y) + p.max_lever)
                # the tilted approaches are tried at the best slices of the first one and at every other slice
                step = p.mesh_slice_step * (2 if k >= len(own) else 1)
                slices = sorted({*best_s, *np.round(np.arange(lo, hi + 1e-9, step), 6)}) if k >= len(own) else (
                    np.arange(lo, hi + 1e-9, step))
                found = []
                for s in slices:
                    i0, i1 = np.searchsorted(b_sorted, [s - w, s + w])
                    found += _slice((x, y, z), P, N, order[i0:i1], com, float(s), box, p)
                kept = _spread(found, y, np.asarray(box.pos, float), p)
                if k == 0:
                    best_s = sorted({round(float((g.T_base_tcp[:3, 3] - box.pos) @ y), 6) for g in kept})
                out += kept
    return sorted(out, key=lambda g: _prescore(g, p))[: p.max_candidates]

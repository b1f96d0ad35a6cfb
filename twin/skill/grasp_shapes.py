"""Pinch candidates for objects of any shape: a box with ``points`` (its surface, box frame).

A vertical approach, and for each horizontal closing axis (either sign) the object is sliced
every ``slice_step`` along y; at slice s the pad centre sits ``depth`` below the slice's top
(half way down a thinner slice, never lower than ``table_clearance`` above the table for the
finger tips); finger A closes to
c_A = max x·p over the points within finger A's width of s and above the pad bottom, B/C to
c_B = min x·p within their width; the width c_A − c_B must fit ``max_width`` and the pad band
must hold material spanning ``solid_fraction`` of it. Slices are tried nearest the centroid
first, only within ``max_lever`` of it: a pinch resists little torque about its closing axis.

The candidates are `twin.skill.grasp.Grasp` records; `twin.skill.grasp_rank` ranks them like cuboid ones.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from twin.geometry.box import Box
from twin.geometry.transforms import quat_to_matrix
from twin.robot.pinch_model import volumes_for_gap
from twin.skill.grasp import Z_DOWN, Grasp, GraspParams, up_axis


@lru_cache(maxsize=1)
def deepest_tip() -> float:
    """How far the finger tips reach past the TCP along the approach at the deepest opening (m)."""
    return max(volumes_for_gap(float(w)).tip_z for w in np.linspace(0.02, 0.1247, 12))


def shape_candidates(box: Box, params: GraspParams) -> list[Grasp]:
    """Vertical pinch candidates for a box with ``points`` (see the module docstring)."""
    assert box.points is not None
    R = quat_to_matrix(box.quat)
    pos = np.asarray(box.pos, float)
    rel = np.asarray(box.points, float) @ R.T  # world offsets from the box centre
    z = pos[2] + rel[:, 2]
    size = np.asarray(box.size, float)
    up = up_axis(R)
    centroid = rel.mean(axis=0)
    out: list[Grasp] = []
    for ax in sorted((i for i in range(3) if i != up), key=lambda i: size[i]):
        x = R[:, ax].copy()
        x[2] = 0.0
        if np.linalg.norm(x) < 1e-6:
            continue
        x /= np.linalg.norm(x)
        for sign in (1.0, -1.0):
            xs = sign * x
            y = np.cross(Z_DOWN, xs)
            cc, ly = rel @ xs, rel @ y
            found = []
            for s in np.arange(ly.min(), ly.max() + 1e-9, params.slice_step):
                g = _slice_grasp(pos, xs, y, cc, ly, z, float(s), ax, params)
                if g is not None and abs(s - centroid @ y) <= params.max_lever:
                    g.shift = float(s - centroid @ y)
                    found.append((abs(g.shift), g.width, g))
            out += [g for _, _, g in sorted(found, key=lambda t: (round(t[0] / 0.02), t[1]))]
    return out


def _slice_grasp(pos: np.ndarray, x: np.ndarray, y: np.ndarray, c: np.ndarray, ly: np.ndarray, z: np.ndarray,
                 s: float, ax: int, params: GraspParams) -> Grasp | None:
    pad = np.abs(ly - s) <= params.pad_half_width
    if not pad.any():
        return None
    t, b = float(z[pad].max()), float(z[pad].min())
    tip = deepest_tip()  # finger tips below the TCP, whatever the opening
    zg = max(t - min(params.depth, 0.5 * (t - b)), params.table_z + tip + params.table_clearance)
    above = z >= zg - 0.5 * params.pad_height
    side_a = above & (np.abs(ly - s) <= 0.5 * params.finger_width_a)
    side_bc = above & (np.abs(ly - s) <= 0.5 * params.finger_width_bc)
    band = pad & (np.abs(z - zg) <= 0.5 * params.pad_height)
    if not (side_a.any() and band.any()):
        return None
    c_a, c_b = float(c[side_a].max()), float(c[side_bc].min())
    width = c_a - c_b
    if not params.min_width <= width <= params.max_width:
        return None
    if float(np.ptp(c[band])) < params.solid_fraction * width:
        return None
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(Z_DOWN, x), Z_DOWN])
    T[:3, 3] = pos + 0.5 * (c_a + c_b) * x + s * y
    T[2, 3] = zg
    top = float(z[side_bc].max())
    return Grasp(T, width, ax, top, width + 2 * params.open_margin, top - zg, 0.0, 0.0, shaped=True)



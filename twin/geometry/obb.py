"""Oriented boxes and the separating-axis test, batched over many pairs (pure numpy).

An `OBB` is a centre ``c`` (3,), a rotation ``R`` (3, 3) whose columns are the box axes, and half
extents ``h`` (3,), all in one frame (the base frame unless said otherwise), metres.

For two boxes A and B and a unit axis ``L`` the projections overlap by

    o(L) = r_A(L) + r_B(L) − |(c_B − c_A)·L|,   r_X(L) = Σ_k h_X,k |R_X,k · L|.

The boxes intersect iff o(L) > 0 on all 15 axes (3 + 3 face normals and the 9 edge cross
products; a cross product of parallel edges is skipped). `penetration` returns min_L o(L): the
depth along the best separating direction (> 0 when the boxes intersect), `retreat` the distance
``t ≥ 0`` that A must move along a unit direction ``u`` before some axis separates the boxes.
Moving A by t·u changes the centre offset on L to s − t k (s = (c_B − c_A)·L, k = u·L); the
projections part once |s − t k| ≥ r (r = r_A + r_B, i.e. o + |s|), first at

    t(L) = (s + r)/k  for k > 0,   (s − r)/k  for k < 0   (moving through the overlap and out
    the other side when u points that way),   t = min_L t(L)   (0 when already apart).

Both take arrays of boxes, A (N, …) against B (M, …), and return (N, M) arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.geometry.box import Box
from twin.geometry.transforms import quat_to_matrix

_EPS = 1e-9


@dataclass(frozen=True)
class OBB:
    """Oriented box: centre (3,), rotation (3, 3) with the box axes as columns, half extents (3,)."""

    centre: np.ndarray
    R: np.ndarray
    half: np.ndarray

    def transformed(self, T: np.ndarray) -> OBB:
        """This box (given in a frame F) expressed in the frame where ``T`` = T_world_F."""
        return OBB(T[:3, :3] @ self.centre + T[:3, 3], T[:3, :3] @ self.R, self.half)


def box_obb(box: Box, inflate: float = 0.0) -> OBB:
    return OBB(np.asarray(box.pos, float), quat_to_matrix(box.quat), 0.5 * np.asarray(box.size, float) + inflate)


def stack(boxes: list[OBB]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres (N, 3), rotations (N, 3, 3), halves (N, 3) of a list of boxes."""
    if not boxes:
        return np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3))
    return (np.array([b.centre for b in boxes], float), np.array([b.R for b in boxes], float),
            np.array([b.half for b in boxes], float))


Boxes = tuple[np.ndarray, np.ndarray, np.ndarray]


def _sat(a: Boxes, b: Boxes, u: np.ndarray | None = None
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """For every pair and the 15 axes: overlap o(L), signed centre offset s = (c_B − c_A)·L, a
    validity mask, and (when ``u`` (N, 3) is given) k = u_i·L — each (N, M, 15), in A's frame
    with C = R_Aᵀ R_B (Gottschalk's formulation; cross axes normalised by √(1 − C_ij²))."""
    ca, Ra, ha = a
    cb, Rb, hb = b
    C = np.einsum("nki,mkj->nmij", Ra, Rb)  # (n, m, 3, 3)
    aC = np.abs(C) + 1e-12
    t = np.einsum("nki,nmk->nmi", Ra, cb[None, :, :] - ca[:, None, :])  # (n, m, 3), A's frame
    ha_, hb_ = ha[:, None, :], hb[None, :, :]
    ra_a, rb_a = np.broadcast_to(ha_, t.shape), np.einsum("nmij,mj->nmi", aC, hb)
    ra_b, rb_b = np.einsum("nmij,ni->nmj", aC, ha), np.broadcast_to(hb_, t.shape)
    s_a, s_b = t, np.einsum("nmij,nmi->nmj", C, t)
    i1, i2 = [1, 2, 0], [2, 0, 1]  # (i+1)%3, (i+2)%3
    # cross axes A_i x B_j, as (n, m, 3 i, 3 j)
    ra_x = ha[:, None, i1, None] * aC[:, :, i2, :] + ha[:, None, i2, None] * aC[:, :, i1, :]
    rb_x = hb[None, :, None, i1] * aC[:, :, :, i2] + hb[None, :, None, i2] * aC[:, :, :, i1]
    s_x = t[:, :, i2, None] * C[:, :, i1, :] - t[:, :, i1, None] * C[:, :, i2, :]
    norm = np.sqrt(np.clip(1.0 - C ** 2, 0.0, 1.0))
    valid_x = norm > 1e-6
    inv = np.where(valid_x, 1.0 / np.where(valid_x, norm, 1.0), 0.0)
    n, m = t.shape[:2]
    r = np.concatenate([ra_a + rb_a, ra_b + rb_b, ((ra_x + rb_x) * inv).reshape(n, m, 9)], axis=2)
    s = np.concatenate([s_a, s_b, (s_x * inv).reshape(n, m, 9)], axis=2)
    valid = np.concatenate([np.ones((n, m, 6), bool), valid_x.reshape(n, m, 9)], axis=2)
    k = None
    if u is not None:
        ua = np.einsum("nki,nk->ni", Ra, u)[:, None, :]  # (n, 1, 3)
        k_a = np.broadcast_to(ua, t.shape)
        k_b = np.einsum("nmij,nmi->nmj", C, np.broadcast_to(ua, t.shape))
        k_x = ua[:, :, i2, None] * C[:, :, i1, :] - ua[:, :, i1, None] * C[:, :, i2, :]
        k = np.concatenate([k_a, k_b, (k_x * inv).reshape(n, m, 9)], axis=2)
    return r - np.abs(s), s, valid, k


def penetration(a: Boxes, b: Boxes) -> np.ndarray:
    """(N, M) min over the separating axes of the projection overlap (m); > 0 iff A_i ∩ B_j ≠ ∅.

    For separated boxes the value is ≤ 0 (its magnitude is a lower bound of their distance)."""
    if len(a[0]) == 0 or len(b[0]) == 0:
        return np.full((len(a[0]), len(b[0])), -np.inf)
    overlap, _, valid, _ = _sat(a, b)
    return np.min(np.where(valid, overlap, np.inf), axis=-1)


def retreat(a: Boxes, b: Boxes, u: np.ndarray) -> np.ndarray:
    """(N, M) distance (m) that box A_i must travel along the unit direction ``u_i`` ((N, 3) or
    (3,)) until it no longer intersects B_j; 0 where they are already apart."""
    n, m = len(a[0]), len(b[0])
    if n == 0 or m == 0:
        return np.zeros((n, m))
    u = np.broadcast_to(np.asarray(u, float), (n, 3))
    overlap, s, valid, k = _sat(a, b, u)
    assert k is not None
    # moving A by t u changes s by -t k; separation on L needs |s - t k| >= r, r = overlap + |s|
    r = overlap + np.abs(s)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(k > _EPS, (s + r) / k, np.where(k < -_EPS, (s - r) / k, np.inf))
    t = np.where(valid & (t >= 0), t, np.inf)
    apart = np.min(np.where(valid, overlap, np.inf), axis=-1) <= 0.0
    return np.where(apart, 0.0, np.min(t, axis=-1))


def overlap(a: OBB, b: OBB) -> bool:
    """True when the two oriented boxes intersect."""
    return bool(penetration(stack([a]), stack([b]))[0, 0] > 0.0)


def column(o: OBB, height: float = 0.5, shrink: float = 0.9) -> OBB:
    """The space over a box: a world-vertical prism from its centre up ``height`` m, over its
    shadow on the table (the box's extent along the horizontal directions of its flattest axis
    and the one across it) shrunk to ``shrink``."""
    up = int(np.argmax(np.abs(o.R[2, :])))
    a = o.R[:, (up + 1) % 3].copy()
    a[2] = 0.0
    if np.linalg.norm(a) < 1e-6:
        a = o.R[:, (up + 2) % 3].copy()
        a[2] = 0.0
    a /= np.linalg.norm(a)
    b = np.array([-a[1], a[0], 0.0])
    reach = [float(np.sum(o.half * np.abs(o.R.T @ d))) for d in (a, b)]
    R = np.column_stack([a, b, [0.0, 0.0, 1.0]])
    return OBB(o.centre + np.array([0.0, 0.0, 0.5 * height]), R,
               np.array([shrink * reach[0], shrink * reach[1], 0.5 * height]))

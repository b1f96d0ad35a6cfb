"""Surface normals and curvature by PCA on local neighbourhoods of an organised point grid.

The neighbourhood of a pixel is the ``window``×``window`` block of pixels around it, the
organised-cloud equivalent of a k-nearest-neighbour search: on a depth image the pixel
neighbours *are* the spatial neighbours, except across depth discontinuities. Those are cut
out: a neighbour counts only when its range (distance to the camera) is close to the centre's
(see `estimate_normals`), so a box top keeps clean, flat neighbourhoods right up to its edge and
a narrow, partly hidden top still yields seeds. Where two faces of one box meet (no depth step)
the mixed neighbourhood shows up as high curvature, which region growing treats as an edge.

For the neighbourhood covariance ``C = E[p pᵀ] − μ μᵀ`` (sums over the window offsets)
with eigenvalues λ0 ≤ λ1 ≤ λ2, the normal is the eigenvector of λ0, flipped to face the
camera, and the *surface variation* (curvature) is ``σ = λ0 / (λ0 + λ1 + λ2)`` ∈ [0, 1/3]
(0 on a plane). Eigenvalues come from the closed-form trigonometric solution of the 3×3
characteristic polynomial, eigenvectors from the cross product of two rows of ``C − λ0 I``;
both fully vectorised.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from twin.errors import UsageError

FloatArray = NDArray[np.float64]


def _smallest_eig(c: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Smallest eigenvalue, trace and unit eigenvector of symmetric (N, 3, 3) matrices."""
    a00, a11, a22 = c[:, 0, 0], c[:, 1, 1], c[:, 2, 2]
    a01, a02, a12 = c[:, 0, 1], c[:, 0, 2], c[:, 1, 2]
    q = (a00 + a11 + a22) / 3.0
    p1 = a01**2 + a02**2 + a12**2
    p = np.sqrt(np.maximum(((a00 - q) ** 2 + (a11 - q) ** 2 + (a22 - q) ** 2 + 2 * p1) / 6.0,
                           1e-30))
    b = (c - q[:, None, None] * np.eye(3)) / p[:, None, None]
    r = np.clip(np.linalg.det(b) / 2.0, -1.0, 1.0)
    lam0 = q + 2.0 * p * np.cos(np.arccos(r) / 3.0 + 2.0 * np.pi / 3.0)
    m = c - lam0[:, None, None] * np.eye(3)
    cands = np.stack([np.cross(m[:, 0], m[:, 1]), np.cross(m[:, 0], m[:, 2]),
                      np.cross(m[:, 1], m[:, 2])], axis=1)
    norms = np.linalg.norm(cands, axis=2)
    best = np.argmax(norms, axis=1)
    rows = np.arange(len(c))
    vec = cands[rows, best] / np.maximum(norms[rows, best], 1e-300)[:, None]
    return np.maximum(lam0, 0.0), 3.0 * q, vec


def estimate_normals(points: FloatArray, viewpoint: FloatArray, window: int = 3,
                     min_neighbours: int = 4, pixel_angle: float = 0.0046,
                     max_slope: float = 2.0, jump_floor: float = 0.002
                     ) -> tuple[FloatArray, FloatArray]:
    """Normals (H, W, 3) and curvature (H, W) of an organised (H, W, 3) base-frame grid.

    ``viewpoint`` is the camera centre in the base frame; normals point towards it.
    ``pixel_angle`` (rad) is the angle between adjacent grid rays (stride / fx). A neighbour at
    ``k`` cells (Chebyshev) enters the window only if its range differs from the centre's by less
    than ``max_slope · k · r · pixel_angle + jump_floor`` (a surface steeper than atan(max_slope)
    to the ray, or a depth step, splits neighbourhoods). Pixels that are invalid (NaN) or have
    fewer than ``min_neighbours`` such neighbours get NaN normals and curvature 1 (never a seed
    of region growing).
    """
    if points.ndim != 3 or points.shape[2] != 3:
        raise UsageError(f"points must be an organised (H, W, 3) grid, got {points.shape}")
    if window < 3 or window % 2 == 0:
        raise UsageError(f"window must be an odd integer >= 3, got {window}")
    h, w, _ = points.shape
    normals = np.full((h, w, 3), np.nan)
    curvature = np.ones((h, w))
    valid = np.all(np.isfinite(points), axis=2)
    if not np.any(valid):
        return normals, curvature
    centre = points[valid].mean(axis=0)
    rng_ = np.linalg.norm(points - viewpoint, axis=2)
    r = window // 2
    pad_p = np.pad(points - centre, ((r, r), (r, r), (0, 0)), constant_values=np.nan)
    pad_r = np.pad(rng_, r, constant_values=np.nan)
    count = np.zeros((h, w))
    s = np.zeros((h, w, 3))
    ss = np.zeros((h, w, 6))
    pairs = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
    step = max_slope * rng_ * pixel_angle
    for dv in range(-r, r + 1):
        for du in range(-r, r + 1):
            q = pad_p[r + dv:r + dv + h, r + du:r + du + w]
            with np.errstate(invalid="ignore"):
                inc = np.abs(pad_r[r + dv:r + dv + h, r + du:r + du + w] - rng_) < (
                    step * max(abs(dv), abs(du)) + jump_floor)
            qz = np.where(inc[..., None], q, 0.0)
            count += inc
            s += qz
            for k, (i, j) in enumerate(pairs):
                ss[..., k] += qz[..., i] * qz[..., j]
    ok = valid & (count >= min_neighbours)
    if not np.any(ok):
        return normals, curvature
    inv = 1.0 / count[ok]
    mu = s[ok] * inv[:, None]
    m2 = ss[ok] * inv[:, None]
    cov = np.empty((len(mu), 3, 3))
    for k, (i, j) in enumerate(pairs):
        cov[:, i, j] = cov[:, j, i] = m2[:, k] - mu[:, i] * mu[:, j]
    lam0, trace, vec = _smallest_eig(cov)
    to_cam = viewpoint - points[ok]
    vec *= np.where(np.einsum("ij,ij->i", vec, to_cam) < 0, -1.0, 1.0)[:, None]
    normals[ok] = vec
    curvature[ok] = lam0 / np.maximum(trace, 1e-30)
    return normals, curvature

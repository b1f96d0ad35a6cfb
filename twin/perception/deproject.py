"""Depth image ↔ points in the base frame, workspace crop and table-plane removal.

Points stay *organised*: a depth image of H×W pixels gives an (H', W', 3) grid of base-frame
points (NaN where the depth is invalid), H' = ceil(H/stride). Pixel (u, v) = (column, row) with
depth z (m, along the optical axis) deprojects to ``p_cam = z·((u-cx)/fx, (v-cy)/fy, 1)`` in the
camera's OpenCV frame, then ``p_base = T_base_cam · p_cam`` (see `twin.perception.camera`).

The table is the plane ``n·p + d = 0`` with ``n`` pointing up; ``known_table_plane`` is the
nominal ``z = table_z``, ``fit_table_plane`` refines it by RANSAC for a real camera whose table
height or tilt is not known exactly.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from twin.errors import UsageError
from twin.perception.camera import CameraModel

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def pixel_grid(camera: CameraModel, stride: int = 1) -> tuple[FloatArray, FloatArray]:
    """Column and row coordinates (u, v) of the sampled pixels, each of shape (H', W')."""
    if stride < 1:
        raise UsageError(f"stride must be an integer >= 1, got {stride}")
    u = np.arange(0, camera.width, stride, dtype=float)
    v = np.arange(0, camera.height, stride, dtype=float)
    uu, vv = np.meshgrid(u, v)
    return uu, vv


def deproject(depth: NDArray[np.floating], camera: CameraModel, stride: int = 1) -> FloatArray:
    """Organised (H', W', 3) points in the base frame (m); NaN where depth is NaN, ≤ 0 or inf."""
    depth = np.asarray(depth)
    if depth.shape != (camera.height, camera.width):
        raise UsageError(f"depth has shape {depth.shape}, the camera is "
                         f"{camera.height}x{camera.width} (rows x columns)")
    z = depth[::stride, ::stride].astype(float)
    z[~(np.isfinite(z) & (z > 0))] = np.nan
    uu, vv = pixel_grid(camera, stride)
    p_cam = np.stack([(uu - camera.cx) / camera.fx * z, (vv - camera.cy) / camera.fy * z, z], -1)
    R, t = camera.T_base_cam[:3, :3], camera.T_base_cam[:3, 3]
    out: FloatArray = p_cam @ R.T + t
    return out


def project(points: NDArray[np.floating], camera: CameraModel) -> tuple[FloatArray, FloatArray]:
    """Pixel coordinates (N, 2) as (u, v) and depth (N,) of base-frame points (N, 3)."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    T_cam_base = np.linalg.inv(camera.T_base_cam)
    p_cam = p @ T_cam_base[:3, :3].T + T_cam_base[:3, 3]
    z = p_cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([camera.fx * p_cam[:, 0] / z + camera.cx,
                       camera.fy * p_cam[:, 1] / z + camera.cy], -1)
    return uv, z


def crop_mask(points: FloatArray, lo: tuple[float, float, float],
              hi: tuple[float, float, float]) -> BoolArray:
    """True for points inside the axis-aligned workspace box [lo, hi] (base frame, m)."""
    lo_a, hi_a = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    if np.any(lo_a >= hi_a):
        raise UsageError(f"workspace box needs lo < hi on every axis, got lo={lo}, hi={hi}")
    with np.errstate(invalid="ignore"):
        inside: BoolArray = np.all((points >= lo_a) & (points <= hi_a), axis=-1)
    return inside


def known_table_plane(table_z: float) -> FloatArray:
    """Plane coefficients (nx, ny, nz, d) of the horizontal table top z = table_z."""
    return np.array([0.0, 0.0, 1.0, -float(table_z)])


def plane_height(points: FloatArray, plane: FloatArray) -> FloatArray:
    """Signed distance (m) of points above the plane (positive on the normal's side)."""
    out: FloatArray = points @ plane[:3] + plane[3]
    return out


def fit_table_plane(points: FloatArray, table_z: float, band: float = 0.03,
                    max_tilt_deg: float = 10.0, tol: float = 0.004, iterations: int = 200,
                    rng: np.random.Generator | None = None, min_inliers: int = 200) -> FloatArray:
    """RANSAC plane among the points within ``band`` of the nominal table height.

    Samples 3 points per hypothesis, keeps planes tilted less than ``max_tilt_deg`` from
    horizontal, scores by inliers within ``tol``, refits by least squares (SVD) on the best
    inliers. Falls back to the nominal plane when fewer than ``min_inliers`` points support it
    (the table may be almost hidden by the pile). Deterministic for a given ``rng`` (default
    seed 0).
    """
    rng = rng if rng is not None else np.random.default_rng(0)
    cand = table_candidates(points, table_z, band)
    nominal = known_table_plane(table_z)
    if len(cand) < min_inliers:
        return nominal
    sample = cand[rng.choice(len(cand), size=min(len(cand), 5000), replace=False)]
    idx = rng.integers(0, len(sample), size=(iterations, 3))
    a, b, c = sample[idx[:, 0]], sample[idx[:, 1]], sample[idx[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-12
    n[ok] /= norm[ok, None]
    n *= np.sign(n[:, 2:3] + 1e-300)
    ok &= n[:, 2] > np.cos(np.deg2rad(max_tilt_deg))
    if not np.any(ok):
        return nominal
    d = -np.einsum("ij,ij->i", n, a)
    scores = (np.abs(sample @ n[ok].T + d[ok]) < tol).sum(axis=0)
    best = np.flatnonzero(ok)[int(np.argmax(scores))]
    inl = cand[np.abs(cand @ n[best] + d[best]) < tol]
    if len(inl) < min_inliers:
        return nominal
    centre = inl.mean(axis=0)
    normal = np.linalg.svd(inl - centre, full_matrices=False)[2][-1]
    normal = normal if normal[2] > 0 else -normal
    return np.array([*normal, -float(normal @ centre)])


def table_candidates(points: FloatArray, table_z: float, band: float) -> FloatArray:
    """The points (N, 3) within ``band`` (m) of the nominal table height: where a plane fit looks."""
    p = points.reshape(-1, 3)
    with np.errstate(invalid="ignore"):
        return p[np.abs(p[:, 2] - table_z) < band]

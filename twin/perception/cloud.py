"""Point-cloud operations on open3d: depth → organised cloud, normals + curvature, table plane,
outlier removal. open3d types never leave this module: inputs and outputs are numpy arrays.

Frames and units: base frame (= MuJoCo world), metres. Grids are *organised*: an (H', W', 3)
array of points, one per sampled pixel, NaN where the depth is invalid, so that downstream
stages (region growing, cap rectangles) keep pixel adjacency.

* `organised_cloud`: ``open3d.geometry.PointCloud.create_from_depth_image`` with the pinhole
  intrinsics and the extrinsic ``T_cam_base = T_base_cam⁻¹`` (open3d's extrinsic maps world to
  camera), ``project_valid_depth_only=False`` to keep the grid. Same math as
  `twin.perception.deproject.deproject` (``p_cam = z·((u−cx)/fx, (v−cy)/fy, 1)``).
* `normals_curvature`: open3d's covariance estimation on hybrid KD-tree neighbourhoods
  (``radius`` m, at most ``max_nn`` points; a depth step larger than the radius splits
  neighbourhoods by itself), normals from those covariances, oriented towards the camera
  centre. Curvature (surface variation) ``σ = λ0 / (λ0 + λ1 + λ2)`` with ``λ0 = nᵀ C n`` (the
  Rayleigh quotient of the normal, the smallest eigenvalue) and the trace of ``C``.
* `table_plane`: RANSAC ``segment_plane`` among points within ``band`` of the nominal table
  height; refused (nominal plane returned) when tilted more than ``max_tilt_deg`` or supported
  by fewer than ``min_inliers`` points. Seeded through ``open3d.utility.random.seed``.
* `outlier_mask`: statistical outlier removal (a point whose mean distance to its ``nb``
  nearest neighbours exceeds the mean by ``std_ratio`` σ) — flying pixels of a noisy frame.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from twin.errors import UsageError
from twin.perception.camera import CameraModel
from twin.perception.deproject import known_table_plane, table_candidates

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
if TYPE_CHECKING:
    import open3d


def _o3d() -> Any:
    """open3d, imported on first use (≈ 1 s): modules that only import the twin stay fast."""
    import open3d as o3d

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    return o3d


def warm_up() -> None:
    """Import open3d now (≈ 1 s the first time), e.g. before timing a frame."""
    _o3d()


def _pcd(points: FloatArray) -> open3d.geometry.PointCloud:
    o3d = _o3d()
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(points, float)))


def organised_cloud(depth: NDArray[np.floating], camera: CameraModel, stride: int = 1) -> FloatArray:
    """(H', W', 3) base-frame points of every ``stride``-th pixel; NaN where depth ≤ 0 / NaN."""
    d = np.asarray(depth, dtype=np.float32)
    if d.shape != (camera.height, camera.width):
        raise UsageError(f"depth has shape {d.shape}, the camera is "
                         f"{camera.height}x{camera.width} (rows x columns)")
    if stride < 1:
        raise UsageError(f"stride must be an integer >= 1, got {stride}")
    d = np.where(np.isfinite(d) & (d > 0), d, np.float32(0.0))
    o3d = _o3d()
    intr = o3d.camera.PinholeCameraIntrinsic(camera.width, camera.height, camera.fx, camera.fy,
                                             camera.cx, camera.cy)
    pcd = o3d.geometry.PointCloud.create_from_depth_image(
        o3d.geometry.Image(np.ascontiguousarray(d)), intr, np.linalg.inv(camera.T_base_cam),
        depth_scale=1.0, depth_trunc=1e6, stride=stride, project_valid_depth_only=False)
    h, w = -(-camera.height // stride), -(-camera.width // stride)
    out: FloatArray = np.asarray(pcd.points).reshape(h, w, 3)
    return out


def normals_curvature(grid: FloatArray, viewpoint: FloatArray, radius: float = 0.012,
                      max_nn: int = 16) -> tuple[FloatArray, FloatArray]:
    """Normals (H, W, 3) towards ``viewpoint`` and curvature (H, W) of an organised grid.

    Invalid points, and points with fewer than 3 neighbours within ``radius``, get NaN normals
    and curvature 1 (never a region-growing seed)."""
    if grid.ndim != 3 or grid.shape[2] != 3:
        raise UsageError(f"points must be an organised (H, W, 3) grid, got {grid.shape}")
    h, w, _ = grid.shape
    normals = np.full((h, w, 3), np.nan)
    curvature = np.ones((h, w))
    valid = np.all(np.isfinite(grid), axis=2)
    if np.count_nonzero(valid) < 3:
        return normals, curvature
    pts = grid[valid]
    pcd = _pcd(pts)
    param = _o3d().geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=max_nn)
    pcd.estimate_covariances(param)
    pcd.estimate_normals(param)  # reuses the covariances
    pcd.orient_normals_towards_camera_location(np.asarray(viewpoint, float))
    n = np.asarray(pcd.normals)
    cov = np.asarray(pcd.covariances)
    lam0 = np.maximum(np.einsum("ni,nij,nj->n", n, cov, n), 0.0)
    trace = np.trace(cov, axis1=1, axis2=2)
    curv = lam0 / np.maximum(trace, 1e-30)
    # open3d gives a point with fewer than 3 neighbours the identity as covariance (trace 3 m²,
    # against ~1e-4 m² for real neighbourhoods): such points get no normal.
    ok = (trace > 0) & (trace < 1.0)
    normals[valid] = np.where(ok[:, None], n, np.nan)
    curvature[valid] = np.where(ok, curv, 1.0)
    return normals, curvature


def table_plane(points: FloatArray, table_z: float, band: float = 0.03, tol: float = 0.004,
                max_tilt_deg: float = 10.0, iterations: int = 200, min_inliers: int = 200,
                seed: int = 0) -> FloatArray:
    """Plane (nx, ny, nz, d), normal up, of the table seen among ``points`` (..., 3)."""
    cand = table_candidates(points, table_z, band)
    nominal = known_table_plane(table_z)
    if len(cand) < min_inliers:
        return nominal
    _o3d().utility.random.seed(int(seed))
    plane, inliers = _pcd(cand).segment_plane(tol, 3, iterations)
    plane = np.asarray(plane, float)
    plane /= np.linalg.norm(plane[:3])
    plane = plane if plane[2] > 0 else -plane
    if len(inliers) < min_inliers or plane[2] < np.cos(np.deg2rad(max_tilt_deg)):
        return nominal
    return plane


def outlier_mask(grid: FloatArray, nb: int = 12, std_ratio: float = 2.5) -> BoolArray:
    """(H, W) True for valid points that statistical outlier removal rejects."""
    valid = np.all(np.isfinite(grid), axis=2)
    out = np.zeros(valid.shape, dtype=bool)
    if np.count_nonzero(valid) <= nb:
        return out
    _, keep = _pcd(grid[valid]).remove_statistical_outlier(nb_neighbors=nb, std_ratio=std_ratio)
    rejected = np.ones(int(np.count_nonzero(valid)), dtype=bool)
    rejected[np.asarray(keep, dtype=np.int64)] = False
    out[valid] = rejected
    return out

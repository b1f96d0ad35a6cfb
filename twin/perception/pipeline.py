"""`perceive`: one depth frame → per-object boxes, the paper's pipeline end to end.

depth (m) ─► [denoise: decimation + edge-guarded mean, noisy frames] ─► organised point cloud
in the base frame (every ``stride``-th pixel; open3d) ─► crop to the workspace box ─► remove the
table plane (nominal z = table_z, or open3d RANSAC) ─► [statistical outlier removal, open3d]
─► normals and curvature on open3d KD-tree neighbourhoods ─► curvature-constrained region
growing (faces) ─► caps + sides → objects ─► oriented boxes and AABBs (`twin.perception.boxes`).

``backend="legacy"`` runs the first, hand-written pipeline instead (scipy median filter, numpy
deprojection, window PCA normals, numpy RANSAC), kept to benchmark old against new.

Pure function of (depth, camera, params): no renderer, no simulator state. An empty or all-NaN
frame, a camera that sees no workspace, or a bare table give an empty, valid result.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from twin.errors import UsageError
from twin.geometry.box import Box
from twin.perception.boxes import BoxFitParams, fit_boxes
from twin.perception.camera import CameraModel
from twin.perception.cloud import normals_curvature, organised_cloud, outlier_mask, table_plane
from twin.perception.denoise import denoise_depth
from twin.perception.deproject import (
    crop_mask,
    deproject,
    fit_table_plane,
    known_table_plane,
    pixel_grid,
    plane_height,
)
from twin.perception.normals import estimate_normals
from twin.perception.segment import region_grow
from twin.sim.physics import TABLE_TOP_Z

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
TABLE_MODES = ("known", "ransac")
BACKENDS = ("open3d", "legacy")


@dataclass(frozen=True)
class PerceptionParams:
    """Thresholds of every stage (SI units; angles in degrees; windows in grid cells).

    The workspace crop is the base-frame box ``workspace_xy_lo..hi`` × ``table_z +
    workspace_height``, less the ``exclude_xy`` rectangles (x0, y0, x1, y1); the defaults cover
    the table around the pile at (0.5, 0) and leave out the work cell's drop bin.
    """

    stride: int = 2
    backend: str = "open3d"
    denoise: int = 0  # decimation factor of the denoiser (0: off; open3d backend)
    denoise_jump_m: float = 0.012
    denoise_passes: int = 2
    outliers: bool = False  # statistical outlier removal (open3d backend)
    normal_radius: float = 0.012
    normal_max_nn: int = 16
    median_px: int = 0  # legacy backend only
    table_z: float = TABLE_TOP_Z
    table: str = "known"
    table_tol: float = 0.005
    workspace_xy_lo: tuple[float, float] = (0.12, -0.5)
    workspace_xy_hi: tuple[float, float] = (1.0, 0.5)
    workspace_height: tuple[float, float] = (-0.05, 1.1)  # above table_z
    exclude_xy: tuple[tuple[float, float, float, float], ...] = ((-0.07, -0.67, 0.27, -0.33),)
    normal_window: int = 3
    normal_jump_m: float = 0.002
    angle_deg: float = 10.0
    curvature_max: float = 0.01
    plane_tol: float = 0.003
    min_points: int = 30
    seed: int = 0
    fit: BoxFitParams = field(default_factory=BoxFitParams)

    @staticmethod
    def for_noisy_depth(**overrides: object) -> PerceptionParams:
        """Settings for RealSense-like noise (σ ≈ 6 mm at 1.3 m): 2× decimation and the
        edge-guarded mean (`twin.perception.denoise`, like RealSense's decimation + spatial
        filters), outlier removal, wider normal neighbourhoods, looser tolerances."""
        base: dict[str, object] = dict(stride=1, denoise=2, outliers=True, normal_radius=0.016,
                                       normal_max_nn=24, plane_tol=0.006, angle_deg=15.0,
                                       curvature_max=0.02, table_tol=0.01)
        base.update(overrides)
        return PerceptionParams(**base)  # type: ignore[arg-type]

    @staticmethod
    def legacy(noisy: bool = False, **overrides: object) -> PerceptionParams:
        """The first pipeline's settings (hand-written stages; 7×7 median when ``noisy``)."""
        base: dict[str, object] = dict(backend="legacy")
        if noisy:
            base.update(stride=1, median_px=7, plane_tol=0.006, angle_deg=15.0,
                        curvature_max=0.02, normal_window=7, table_tol=0.01)
        base.update(overrides)
        return PerceptionParams(**base)  # type: ignore[arg-type]

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise UsageError(f"backend {self.backend!r} unknown; allowed: {BACKENDS}")
        if self.denoise not in (0, 1, 2, 4):
            raise UsageError(f"denoise must be 0 (off), 1, 2 or 4, got {self.denoise!r}")
        if self.table not in TABLE_MODES:
            raise UsageError(f"table mode {self.table!r} unknown; allowed: {TABLE_MODES}")
        if not isinstance(self.stride, int) or self.stride < 1:
            raise UsageError(f"stride must be an integer >= 1, got {self.stride!r}")
        if self.median_px not in (0, 3, 5, 7):
            raise UsageError(f"median_px must be 0 (off), 3, 5 or 7, got {self.median_px!r}")
        for name in ("table_tol", "angle_deg", "curvature_max", "plane_tol", "normal_radius"):
            if not getattr(self, name) > 0:
                raise UsageError(f"{name} must be > 0, got {getattr(self, name)!r}")


@dataclass
class PerceptionResult:
    """Detections and, for logging, the organised grid they came from.

    ``points`` (H', W', 3) base-frame points (NaN invalid), ``surface_labels`` / ``object_labels``
    (H', W') per grid point (-1: table, outside, unassigned), ``table_plane`` (nx, ny, nz, d).
    ``boxes`` are oriented (yaw from the cap rectangle), ``aabbs`` the same objects
    axis-aligned; both ordered by x then y and named ``det_00``, ``det_01``, ….
    Grid cell (i, j) covers image pixels ``pixel_step·i … pixel_step·i + block − 1`` (rows;
    columns alike): ``pixel_step = stride·block``, ``block`` the denoiser's decimation (1: none).
    """

    boxes: list[Box]
    aabbs: list[Box]
    points: FloatArray
    surface_labels: IntArray
    object_labels: IntArray
    table_plane: FloatArray
    stride: int
    timings: dict[str, float] = field(default_factory=dict)
    block: int = 1

    @property
    def pixel_step(self) -> int:
        return self.stride * self.block


def perceive(depth: NDArray[np.floating], camera: CameraModel,
             params: PerceptionParams | None = None,
             exclude: Callable[[FloatArray], NDArray[np.bool_]] | None = None) -> PerceptionResult:
    """Run the pipeline on one depth image (m, NaN/0 invalid) seen by ``camera``. ``exclude``
    maps (..., 3) base-frame points to a mask of points to drop (the robot's self-filter)."""
    params = params if params is not None else PerceptionParams()
    t = {"start": time.perf_counter()}
    legacy = params.backend == "legacy"
    block = 1
    if legacy and params.median_px:
        raw = np.asarray(depth, dtype=np.float32)
        depth = ndimage.median_filter(np.nan_to_num(raw, nan=0.0, posinf=0.0),
                                      size=params.median_px)
        depth[~np.isfinite(raw)] = np.nan
    elif not legacy and params.denoise:
        depth, camera = denoise_depth(depth, camera, params.denoise, params.denoise_jump_m,
                                      params.denoise_passes)
        block = params.denoise
    points = (deproject if legacy else organised_cloud)(depth, camera, params.stride)
    lo = (*params.workspace_xy_lo, params.table_z + params.workspace_height[0])
    hi = (*params.workspace_xy_hi, params.table_z + params.workspace_height[1])
    inside = crop_mask(points, lo, hi)
    for x0, y0, x1, y1 in params.exclude_xy:
        with np.errstate(invalid="ignore"):
            inside &= ~((points[..., 0] >= x0) & (points[..., 0] <= x1)
                        & (points[..., 1] >= y0) & (points[..., 1] <= y1))
    if exclude is not None:
        inside &= ~exclude(points)
    points[~inside] = np.nan
    if params.table == "ransac" and legacy:
        plane = fit_table_plane(points, params.table_z, rng=np.random.default_rng(params.seed))
    elif params.table == "ransac":
        plane = table_plane(points, params.table_z, seed=params.seed)
    else:
        plane = known_table_plane(params.table_z)
    with np.errstate(invalid="ignore"):
        height = plane_height(points, plane)
        is_table = inside & (height < params.table_tol)
    obj_pts = points.copy()
    obj_pts[~inside | is_table] = np.nan
    if params.outliers and not legacy:
        obj_pts[outlier_mask(obj_pts)] = np.nan
    t["cloud"] = time.perf_counter()
    # Work on the bounding window of the object points (plus a margin for the ring and the
    # normal window): the pile covers a fraction of the image.
    rows = np.flatnonzero(np.isfinite(obj_pts[..., 0]).any(axis=1))
    cols = np.flatnonzero(np.isfinite(obj_pts[..., 0]).any(axis=0))
    h, w = obj_pts.shape[:2]
    surfaces = np.full((h, w), -1, dtype=np.int64)
    objects = np.full((h, w), -1, dtype=np.int64)
    boxes: list[Box] = []
    aabbs: list[Box] = []
    if len(rows):
        m = params.normal_window + params.fit.ring_px
        win = (slice(max(rows[0] - m, 0), min(rows[-1] + m + 1, h)),
               slice(max(cols[0] - m, 0), min(cols[-1] + m + 1, w)))
        sub = obj_pts[win]
        viewpoint = camera.T_base_cam[:3, 3]
        if legacy:
            normals, curvature = estimate_normals(sub, viewpoint, params.normal_window,
                                                  pixel_angle=params.stride / camera.fx,
                                                  jump_floor=params.normal_jump_m)
        else:
            normals, curvature = normals_curvature(sub, viewpoint, params.normal_radius,
                                                   params.normal_max_nn)
        t["normals"] = time.perf_counter()
        labels = region_grow(sub, normals, curvature, params.angle_deg, params.curvature_max,
                             params.plane_tol, params.min_points)
        t["segment"] = time.perf_counter()
        uu, vv = pixel_grid(camera, params.stride)
        rays_cam = np.stack([(uu[win] - camera.cx) / camera.fx,
                             (vv[win] - camera.cy) / camera.fy, np.ones(uu[win].shape)], -1)
        rays = rays_cam @ camera.T_base_cam[:3, :3].T  # unit optical-axis component
        pitch = params.stride * ((sub - viewpoint) @ camera.T_base_cam[:3, 2]) / camera.fx
        boxes, aabbs, obj = fit_boxes(sub, points[win], rays, viewpoint, labels, height[win],
                                      is_table[win], plane, pitch, params.fit)
        surfaces[win] = labels
        objects[win] = obj
    t.setdefault("normals", time.perf_counter())
    t.setdefault("segment", time.perf_counter())
    t["boxes"] = time.perf_counter()
    stages = ("cloud", "normals", "segment", "boxes")
    prev = ("start", *stages[:-1])
    timings = {s: t[s] - t[p] for s, p in zip(stages, prev, strict=True)}
    return PerceptionResult(boxes, aabbs, obj_pts, surfaces, objects, plane, params.stride,
                            timings, block)

"""Fast depth denoising for RealSense-like frames: decimation, then an edge-guarded mean.

It stands in for the 7×7 median filter of the first pipeline (300–900 ms per 640×480 frame with
scipy) and mirrors the RealSense post-processing chain (decimation filter, then the
edge-preserving spatial filter), all in a few vectorised numpy passes (a few ms per frame).

1. *Decimation* by ``factor`` (2): each ``factor × factor`` block of pixels becomes one pixel,
   the median of its valid depths (NaN when none is valid). For 2×2 blocks that is the mean of
   the two middle values. The decimated image is seen by a camera with the intrinsics scaled
   accordingly (`decimated_camera`): block (i, j) covers pixels ``factor·i … factor·i +
   factor − 1``, so its centre is at ``factor·i + (factor − 1)/2``; ``fx' = fx / factor``,
   ``cx' = (cx − (factor − 1)/2) / factor`` (same for y). Deprojecting the decimated image with
   that camera puts every point on the ray through the block centre: no shift.
2. *Guarded mean*, ``passes`` times: each pixel becomes the mean of the valid pixels of its 3×3
   neighbourhood whose depth is within ``jump_m`` of its own. A depth step larger than
   ``jump_m`` (an object edge) is never averaged across: edges stay sharp.

Units: depth in metres along the optical axis, NaN invalid. Pure function of its inputs.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from twin.errors import UsageError
from twin.perception.camera import CameraModel

FloatArray = NDArray[np.float32]


def decimated_camera(camera: CameraModel, factor: int) -> CameraModel:
    """The camera that sees the ``factor``-decimated image (see the module docstring)."""
    off = (factor - 1) / 2.0
    return replace(camera, width=camera.width // factor, height=camera.height // factor,
                   fx=camera.fx / factor, fy=camera.fy / factor,
                   cx=(camera.cx - off) / factor, cy=(camera.cy - off) / factor)


def decimate(depth: NDArray[np.floating], factor: int = 2) -> FloatArray:
    """Median of the valid depths of each ``factor × factor`` block (m, NaN when none)."""
    if factor < 1:
        raise UsageError(f"decimation factor must be >= 1, got {factor}")
    d = np.asarray(depth, dtype=np.float32)
    if factor == 1:
        return d.copy()
    h, w = d.shape[0] // factor, d.shape[1] // factor
    if factor == 2:
        return _median4([np.ascontiguousarray(d[i:2 * h:2, j:2 * w:2]) for i in (0, 1) for j in (0, 1)])
    blk = d[:h * factor, :w * factor].reshape(h, factor, w, factor).transpose(0, 2, 1, 3)
    flat = blk.reshape(h, w, factor * factor)
    flat = np.where(np.isfinite(flat) & (flat > 0), flat, np.float32(np.nan))
    s = np.sort(flat, axis=2)  # NaN sorts last
    n = np.isfinite(s).sum(axis=2)
    lo = np.take_along_axis(s, np.maximum((n - 1) // 2, 0)[..., None], axis=2)[..., 0]
    hi = np.take_along_axis(s, np.maximum(n // 2, 0)[..., None], axis=2)[..., 0]
    out: FloatArray = np.where(n > 0, 0.5 * (lo + hi), np.float32(np.nan)).astype(np.float32)
    return out


def _median4(planes: list[FloatArray]) -> FloatArray:
    """Per pixel, the median of the valid (finite, > 0) values of four images, without sorting:
    with n valid values, sum S, minimum m and maximum M it is S (n = 1), S/2 (n = 2), S − m − M
    (n = 3), (S − m − M)/2 (n = 4); NaN for n = 0. NaN-skipping ``fmin``/``fmax`` keep it
    branch-free (a few ms less than a sort per 640×480 frame)."""
    with np.errstate(invalid="ignore"):
        valid = [q > 0 for q in planes]  # False for NaN
    qs = [np.where(v, q, np.float32(np.nan)) for q, v in zip(planes, valid, strict=True)]
    n = np.sum(valid, axis=0, dtype=np.int8)
    total = np.fmax(qs[0], 0) + np.fmax(qs[1], 0) + np.fmax(qs[2], 0) + np.fmax(qs[3], 0)
    lo = np.fmin(np.fmin(qs[0], qs[1]), np.fmin(qs[2], qs[3]))
    hi = np.fmax(np.fmax(qs[0], qs[1]), np.fmax(qs[2], qs[3]))
    inner = total - lo - hi
    out = np.select([n == 1, n == 2, n == 3, n == 4], [total, total / 2, inner, inner / 2], np.float32(np.nan))
    return out.astype(np.float32)


def guarded_mean(depth: NDArray[np.floating], jump_m: float = 0.012, passes: int = 2) -> FloatArray:
    """``passes`` rounds of the 3×3 mean over neighbours within ``jump_m`` of the centre."""
    if not jump_m > 0:
        raise UsageError(f"jump_m must be > 0, got {jump_m}")
    d = np.asarray(depth, dtype=np.float32).copy()
    h, w = d.shape
    for _ in range(passes):
        pad = np.pad(d, 1, constant_values=np.nan)
        pad0 = np.fmax(pad, np.float32(0.0))  # NaN -> 0 (depths are > 0): summed times the mask
        total = np.zeros_like(d)
        count = np.zeros_like(d)
        for dv in (0, 1, 2):
            for du in (0, 1, 2):
                q = pad[dv:dv + h, du:du + w]
                with np.errstate(invalid="ignore"):
                    inc = np.abs(q - d) < jump_m  # False where q or d is NaN
                total += pad0[dv:dv + h, du:du + w] * inc
                count += inc
        with np.errstate(invalid="ignore", divide="ignore"):
            d = np.where(count > 0, total / count, np.float32(np.nan)).astype(np.float32)
    return d


def denoise_depth(depth: NDArray[np.floating], camera: CameraModel, factor: int = 2,
                  jump_m: float = 0.012, passes: int = 2) -> tuple[FloatArray, CameraModel]:
    """Decimate then guarded-mean a depth image; returns it with the camera that sees it."""
    d = np.asarray(depth)
    if d.shape != (camera.height, camera.width):
        raise UsageError(f"depth has shape {d.shape}, the camera is "
                         f"{camera.height}x{camera.width} (rows x columns)")
    return guarded_mean(decimate(d, factor), jump_m, passes), decimated_camera(camera, factor)

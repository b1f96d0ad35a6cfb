"""Boxes, point clouds and paths in the 3-D scene (all positions in m, in the frame of the
entity they are logged under: for ``<root>/...`` that is the robot base frame).

* `log_boxes`: `twin.geometry.box.Box` lists (estimated vs true boxes) as `rr.Boxes3D`, half sizes
  ``size / 2``, rotations from ``quat`` (w, x, y, z), labelled with ``Box.name``;
* `log_points`: an (N, 3) cloud, coloured per point or by integer segment labels (-1 = none);
* `log_path`: a planned TCP path, one or more (N, 3) polylines as `rr.LineStrips3D`.

Colours are RGB or RGBA, either 0..255 integers or 0..1 floats.
"""

from __future__ import annotations

import colorsys
from collections.abc import Sequence
from typing import Any

import numpy as np
import rerun as rr
from numpy.typing import ArrayLike, NDArray
from rerun.components import FillMode

from twin.errors import UsageError
from twin.geometry.box import Box
from twin.viz.geometry import quat_xyzw

UNLABELLED_RGB = (128, 128, 128)


def as_rgba(color: ArrayLike, what: str = "color") -> NDArray[np.uint8]:
    """One colour or an (N, 3|4) array of colours -> RGBA uint8 (alpha 255 if absent)."""
    c = np.asarray(color)
    if c.shape[-1:] not in ((3,), (4,)) or c.ndim > 2:
        raise UsageError(f"{what} must be RGB or RGBA (shape (3,), (4,), (N, 3) or (N, 4)), got shape {c.shape}")
    if np.issubdtype(c.dtype, np.floating):
        if c.size and (np.nanmin(c) < 0.0 or np.nanmax(c) > 1.0):
            raise UsageError(f"float {what} values must lie in 0..1; use integers for 0..255")
        c = np.round(c * 255.0)
    elif c.size and (c.min() < 0 or c.max() > 255):
        raise UsageError(f"integer {what} values must lie in 0..255")
    c = c.astype(np.uint8)
    if c.shape[-1] == 3:
        c = np.concatenate([c, np.full((*c.shape[:-1], 1), 255, np.uint8)], axis=-1)
    return c


def label_colors(labels: ArrayLike) -> NDArray[np.uint8]:
    """Deterministic distinct RGBA per integer label (golden-ratio hues); -1 is grey."""
    lab = np.asarray(labels)
    if lab.ndim != 1 or not np.issubdtype(lab.dtype, np.integer):
        raise UsageError(f"labels must be a 1-D integer array, got {lab.dtype} {lab.shape}")
    out = np.empty((lab.size, 4), np.uint8)
    out[:] = (*UNLABELLED_RGB, 255)
    for k in np.unique(lab[lab >= 0]):
        r, g, b = colorsys.hsv_to_rgb((0.61803398875 * float(k)) % 1.0, 0.75, 0.95)
        out[lab == k] = (round(r * 255), round(g * 255), round(b * 255), 255)
    return out


def _points(points: ArrayLike, what: str) -> NDArray[np.float32]:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise UsageError(f"{what} must be an (N, 3) array of positions in m, got shape {p.shape}")
    return p.astype(np.float32)


def log_boxes(
    stream: rr.RecordingStream,
    path: str,
    boxes: Sequence[Box],
    color: ArrayLike = (255, 160, 0),
    *,
    solid: bool = False,
    labels: bool = True,
) -> None:
    """Log ``boxes`` at ``path`` (wireframe unless ``solid``). An empty list clears them."""
    if not all(isinstance(b, Box) for b in boxes):
        raise UsageError("log_boxes takes a sequence of twin.geometry.box.Box")
    n = len(boxes)
    fields: dict[str, Any] = {
        "centers": np.array([b.pos for b in boxes], np.float32).reshape(n, 3),
        "half_sizes": 0.5 * np.array([b.size for b in boxes], np.float32).reshape(n, 3),
        "quaternions": [rr.Quaternion(xyzw=quat_xyzw(b.quat)) for b in boxes],
        "colors": np.repeat(as_rgba(color)[None], n, axis=0),
        "fill_mode": FillMode.Solid if solid else FillMode.MajorWireframe,
    }
    if labels:
        fields["labels"] = [b.name for b in boxes]
    stream.log(path, rr.Boxes3D(**fields))


def log_points(
    stream: rr.RecordingStream,
    path: str,
    points: ArrayLike,
    colors: ArrayLike | None = None,
    labels: ArrayLike | None = None,
    *,
    radius: float = 0.002,
) -> None:
    """Log an (N, 3) point cloud; ``colors`` (one or per point) or integer ``labels`` (N,)."""
    p = _points(points, "points")
    if colors is not None and labels is not None:
        raise UsageError("give log_points either colors or labels, not both")
    fields: dict[str, Any] = {"radii": float(radius)}
    if labels is not None:
        lab = np.asarray(labels)
        if lab.shape != (p.shape[0],):
            raise UsageError(f"labels must have shape ({p.shape[0]},), got {lab.shape}")
        fields["colors"] = label_colors(lab)
        fields["class_ids"] = np.maximum(lab, 0).astype(np.uint16)
    elif colors is not None:
        c = as_rgba(colors, "colors")
        if c.ndim == 2 and c.shape[0] != p.shape[0]:
            raise UsageError(f"colors must be one colour or {p.shape[0]} colours, got {c.shape[0]}")
        fields["colors"] = c
    stream.log(path, rr.Points3D(p, **fields))


def log_path(
    stream: rr.RecordingStream,
    path: str,
    points: ArrayLike | Sequence[ArrayLike],
    color: ArrayLike = (0, 200, 255),
    *,
    radius: float = 0.003,
) -> None:
    """Log a polyline through (N, 3) ``points`` (N >= 2), or a list of such polylines."""
    try:
        dense = np.asarray(points, dtype=np.float64)
    except ValueError:  # ragged: a list of polylines of different lengths
        dense = None
    strips = [dense] if dense is not None and dense.ndim == 2 else list(points)  # type: ignore[arg-type]
    clean = [_points(s, "path points") for s in strips]
    if not clean or any(s.shape[0] < 2 for s in clean):
        raise UsageError("log_path needs at least one polyline of at least 2 points")
    stream.log(path, rr.LineStrips3D(clean, colors=as_rgba(color), radii=float(radius)))

"""Score detections against the simulator's true boxes, counting only what the camera sees.

Visibility of a true object (from the segmentation render, evaluation only):
    * ``visible_px``: pixels whose body is the object;
    * ``top_fraction``: visible pixels of its *top face* (the face whose outward normal is
      closest to +z; pixel whose deprojected point is within ``face_tol`` of that face's plane)
      divided by the pixel area the whole face would cover unoccluded (its four corners
      projected, shoelace area). Clipped to [0, 1].

Matching: Hungarian assignment (scipy ``linear_sum_assignment``) on 3-D centroid distance
between detections and objects with ``visible_px ≥ min_visible_px``; pairs farther than
``gate`` are unmatched. Then
    * recall = matched objects with ``top_fraction ≥ min_top_fraction`` / such objects;
    * precision = matched detections / detections (1 when there are none);
    * centroid error: ‖p_det − p_true‖ (m); size error: max_i |sort(size_det)_i −
      sort(size_true)_i| (m), the worst axis after sorting the extents (sorting is the optimal
      axis correspondence for a box, whose labelling of axes is arbitrary). Medians are over
      the matched objects that count for recall (NaN when there are none).
With ``aabb=True`` the true sizes are the axis-aligned extents of the true boxes, to score the
paper's AABB detections.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from twin.geometry.box import Box
from twin.perception.camera import CameraModel
from twin.perception.deproject import deproject, project

FloatArray = NDArray[np.float64]


@dataclass
class Evaluation:
    recall: float
    precision: float
    centroid_error_median_m: float
    size_error_median_m: float
    n_detections: int
    n_visible: int
    n_eligible: int
    matches: list[tuple[str, str, float, float]] = field(default_factory=list)
    visibility: dict[str, tuple[int, float]] = field(default_factory=dict)

    def metrics(self) -> dict[str, float | int]:
        """The headline numbers, JSON-ready (NaN becomes None)."""
        out: dict[str, float | int] = {}
        for k in ("recall", "precision", "centroid_error_median_m", "size_error_median_m",
                  "n_detections", "n_visible", "n_eligible"):
            out[k] = getattr(self, k)
        return {k: (None if isinstance(v, float) and np.isnan(v) else v)  # type: ignore[misc]
                for k, v in out.items()}


def _rot(q: FloatArray) -> FloatArray:
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def aabb_extents(box: Box) -> FloatArray:
    """World axis-aligned extents of an oriented box (m)."""
    out: FloatArray = np.abs(_rot(box.quat)) @ np.asarray(box.size, dtype=float)
    return out


def visibility(truth: Sequence[Box], segmentation: NDArray[np.integer],
               body_names: Sequence[str], depth: NDArray[np.floating], camera: CameraModel,
               face_tol: float = 0.003) -> dict[str, tuple[int, float]]:
    """``{name: (visible_px, top_fraction)}`` for every true box."""
    points = deproject(depth, camera)
    body_of = {n: i for i, n in enumerate(body_names)}
    out: dict[str, tuple[int, float]] = {}
    for box in truth:
        mask = segmentation == body_of.get(box.name, -2)
        n_px = int(mask.sum())
        if n_px == 0:
            out[box.name] = (0, 0.0)
            continue
        R = _rot(box.quat)
        axis = int(np.argmax(np.abs(R[2])))
        sign = 1.0 if R[2, axis] > 0 else -1.0
        normal = sign * R[:, axis]
        half = np.asarray(box.size, dtype=float) / 2
        face_c = box.pos + normal * half[axis]
        on_face = np.abs((points[mask] - face_c) @ normal) < face_tol
        a, b = [i for i in range(3) if i != axis]
        corners = np.array([face_c + sa * half[a] * R[:, a] + sb * half[b] * R[:, b]
                            for sa, sb in ((1, 1), (-1, 1), (-1, -1), (1, -1))])
        uv, z = project(corners, camera)
        if np.any(z <= 0):
            out[box.name] = (n_px, 0.0)
            continue
        x, y = uv[:, 0], uv[:, 1]
        area = 0.5 * abs(float(x @ np.roll(y, 1) - y @ np.roll(x, 1)))
        frac = float(np.clip(on_face.sum() / max(area, 1.0), 0.0, 1.0))
        out[box.name] = (n_px, frac)
    return out


def evaluate(detections: Sequence[Box], truth: Sequence[Box],
             vis: dict[str, tuple[int, float]], gate: float = 0.05, min_visible_px: int = 20,
             min_top_fraction: float = 0.3, aabb: bool = False) -> Evaluation:
    """Match and score (see the module docstring); ``vis`` comes from `visibility`."""
    visible = [t for t in truth if vis.get(t.name, (0, 0.0))[0] >= min_visible_px]
    eligible = {t.name for t in visible if vis[t.name][1] >= min_top_fraction}
    matches: list[tuple[str, str, float, float]] = []
    if detections and visible:
        P = np.array([d.pos for d in detections], dtype=float)
        Q = np.array([t.pos for t in visible], dtype=float)
        cost = np.linalg.norm(P[:, None] - Q[None], axis=2)
        rows, cols = linear_sum_assignment(np.where(cost > gate, 1e3, cost))
        for i, j in zip(rows, cols, strict=True):
            if cost[i, j] > gate:
                continue
            d, t = detections[i], visible[j]
            t_size = aabb_extents(t) if aabb else np.asarray(t.size, dtype=float)
            size_err = float(np.max(np.abs(np.sort(d.size) - np.sort(t_size))))
            matches.append((d.name, t.name, float(cost[i, j]), size_err))
    counted = [m for m in matches if m[1] in eligible]
    recall = len(counted) / len(eligible) if eligible else 1.0
    precision = len(matches) / len(detections) if detections else 1.0
    c_err = float(np.median([m[2] for m in counted])) if counted else float("nan")
    s_err = float(np.median([m[3] for m in counted])) if counted else float("nan")
    return Evaluation(recall, precision, c_err, s_err, len(detections), len(visible),
                      len(eligible), matches, vis)

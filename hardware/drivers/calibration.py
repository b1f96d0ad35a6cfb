"""Camera-to-base calibration file: the pose of the depth camera's optical frame in the robot base.

Format (JSON, UTF-8)::

    {
      "format": "clutternav-camera-calibration/1",
      "T_base_cam": [[r11, r12, r13, tx],
                     [r21, r22, r23, ty],
                     [r31, r32, r33, tz],
                     [0,   0,   0,   1 ]],
      "camera_serial": "optional, the RealSense serial number",
      "note": "optional free text (how and when it was measured)"
    }

``T_base_cam`` maps points from the camera's OpenCV optical frame (x right, y down, z along the
optical axis — RealSense's deprojection frame) to the UR base frame, metres. On load it must be
a rigid transform: 16 finite numbers, last row ``0 0 0 1`` (±1e-9), rotation orthonormal
(``‖RᵀR − I‖_max ≤ 1e-6``) with ``det R = +1`` (±1e-6), translation within 5 m of the base.
Anything else is a `twin.errors.DataError` naming the file and the field or the defect.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from twin.errors import DataError, UsageError
from twin.schema import Schema, list_of, number, read_json, text

FORMAT = "clutternav-camera-calibration/1"
ORTHO_TOL = 1e-6
MAX_TRANSLATION_M = 5.0


def validate_transform(T: Any, where: str = "T_base_cam") -> np.ndarray:
    """The 4×4 rigid transform ``T`` as a float array, or `UsageError` saying what is wrong."""
    try:
        M = np.array(T, dtype=np.float64)
    except (TypeError, ValueError):
        raise DataError(f"{where}: must be a 4x4 array of numbers") from None
    if M.shape != (4, 4):
        raise DataError(f"{where}: must be 4x4 (rows of [R | t] and 0 0 0 1), got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise DataError(f"{where}: holds NaN or infinite values")
    if np.max(np.abs(M[3] - [0.0, 0.0, 0.0, 1.0])) > 1e-9:
        raise DataError(f"{where}: last row must be 0 0 0 1, got {M[3].tolist()}")
    R = M[:3, :3]
    ortho = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if ortho > ORTHO_TOL:
        raise DataError(f"{where}: rotation is not orthonormal (max |RᵀR − I| = {ortho:.2e} > {ORTHO_TOL:g}); "
                         "a rigid transform is needed (no scale or shear)")
    det = float(np.linalg.det(R))
    if abs(det - 1.0) > ORTHO_TOL:
        raise DataError(f"{where}: rotation has det {det:+.6f}; a proper rotation (det +1) is needed, "
                         "not a reflection")
    if np.linalg.norm(M[:3, 3]) > MAX_TRANSLATION_M:
        raise DataError(f"{where}: camera {np.linalg.norm(M[:3, 3]):.2f} m from the base; "
                         f"more than {MAX_TRANSLATION_M} m is not a work cell (units must be metres)")
    return M


# The file's fields (`twin.schema`): an unknown field, another version, a mistyped or non-finite
# entry is one line naming the file and the field.
CALIBRATION_SCHEMA = Schema("camera calibration", {
    "format": text((FORMAT,)), "T_base_cam": list_of(list_of(number(), 4, 4), 4, 4), "camera_serial": text(),
    "note": text(),
}, required=frozenset({"format", "T_base_cam"}))


def load_calibration(path: str | os.PathLike[str]) -> np.ndarray:
    """``T_base_cam`` from a calibration file (see the module docstring): `CALIBRATION_SCHEMA`,
    then a rigid transform (`validate_transform`)."""
    p = Path(path)
    if not p.exists():
        raise UsageError(f"calibration file {p}: not found")
    data = CALIBRATION_SCHEMA.read(read_json(p), f"calibration file {p}")
    return validate_transform([list(row) for row in data["T_base_cam"]], f"calibration file {p}: T_base_cam")


def save_calibration(path: str | os.PathLike[str], T_base_cam: Any, camera_serial: str = "",
                     note: str = "") -> Path:
    """Validate and write a calibration file (temp file + rename)."""
    T = validate_transform(T_base_cam)
    p = Path(path)
    blob = {"format": FORMAT, "T_base_cam": T.tolist(), "camera_serial": camera_serial, "note": note}
    from twin.io import atomic_path  # temp file beside, the umask's mode, renamed when complete

    with atomic_path(p) as tmp:
        tmp.write_text(json.dumps(blob, indent=2) + "\n", encoding="utf-8")
    return p

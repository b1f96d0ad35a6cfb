"""Depth images with their pinhole camera, placed in the 3-D scene.

Entity layout for ``log_depth(stream, path, depth, camera)``::

    <path>              Transform3D  T_base_cam: the camera frame in the parent's frame (base)
    <path>/image        Pinhole      K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (px), W x H
    <path>/image/depth  DepthImage   range along the optical axis, ``meter`` units per m

The camera frame is taken to be the *optical* (OpenCV) frame: x right, y down, z forward
(``camera_xyz=RDF``); pass ``camera_xyz=rr.ViewCoordinates.RUB`` for a MuJoCo/OpenGL camera
frame (z backward, y up). The viewer back-projects the depth pixels into 3-D with K.

``camera`` is duck-typed (e.g. `twin.perception.camera.CameraModel`): it needs ``width``, ``height`` (px),
``fx``, ``fy``, ``cx``, ``cy`` (px) and ``T_base_cam`` (4x4, m).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import rerun as rr
from numpy.typing import ArrayLike

from twin.errors import UsageError

CAMERA_FIELDS = ("width", "height", "fx", "fy", "cx", "cy", "T_base_cam")


def log_depth(
    stream: rr.RecordingStream,
    path: str,
    depth: ArrayLike,
    camera: Any,
    *,
    meter: float | None = None,
    camera_xyz: Any = None,
) -> None:
    """Log ``depth`` (H, W) seen by ``camera``. ``meter`` defaults to 1 for float depth (m) and
    1000 for uint16 depth (mm, as a RealSense at depth scale 0.001 delivers it)."""
    missing = [f for f in CAMERA_FIELDS if not hasattr(camera, f)]
    if missing:
        raise UsageError(f"camera lacks {', '.join(missing)}; needs {', '.join(CAMERA_FIELDS)}")
    d = np.asarray(depth)
    w, h = int(camera.width), int(camera.height)
    if d.shape != (h, w):
        raise UsageError(f"depth must have shape (height, width) = ({h}, {w}), got {d.shape}")
    if d.dtype == np.uint16:
        units = 1000.0 if meter is None else float(meter)
    elif np.issubdtype(d.dtype, np.floating):
        d = d.astype(np.float32)
        units = 1.0 if meter is None else float(meter)
    else:
        raise UsageError(f"depth must be float (m) or uint16, got {d.dtype}")
    T = np.asarray(camera.T_base_cam, dtype=np.float64)
    if T.shape != (4, 4) or not np.allclose(T[3], [0, 0, 0, 1]):
        raise UsageError(f"camera.T_base_cam must be a 4x4 homogeneous transform, got {T.shape}")
    K = np.array([[camera.fx, 0.0, camera.cx], [0.0, camera.fy, camera.cy], [0.0, 0.0, 1.0]])
    stream.log(path, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
    stream.log(
        f"{path}/image",
        rr.Pinhole(
            image_from_camera=K,
            resolution=[w, h],
            camera_xyz=rr.ViewCoordinates.RDF if camera_xyz is None else camera_xyz,
        ),
    )
    stream.log(f"{path}/image/depth", rr.DepthImage(d, meter=units))

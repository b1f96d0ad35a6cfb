"""Depth from an Intel RealSense (pyrealsense2), as the `twin.perception.camera` conventions want it.

`RealSenseSource` streams depth (z16) and colour, aligns depth to the colour camera
(`rs.align`), and returns ``(depth, camera)``: depth in metres (float32, NaN where the device
reports 0 = no data), ``camera`` a `twin.perception.camera.CameraModel` built from the aligned frame's
intrinsics (``fx, fy, ppx, ppy``: librealsense's pixel centres are at integer coordinates, as
OpenCV's) and the calibrated ``T_base_cam`` (`hardware.drivers.calibration`). Distortion: the D400
depth/colour streams report Brown–Conrady with zero coefficients; a stream with non-zero
coefficients is refused (perception assumes a pinhole).

`SoftwareRealSense` is an *emulator of the data format*: a librealsense ``software_device``
with one depth stream of given intrinsics, into which depth images (e.g. rendered by the twin)
are injected as z16 frames (``depth_units`` m per count); reading goes through the same
librealsense frame path (`rs.syncer`, `depth_frame`, ``get_depth_frame``, stream intrinsics,
`frame_to_depth`) as a real camera. No device is needed.
"""

from __future__ import annotations

import numpy as np
import pyrealsense2 as rs

from twin.errors import UsageError
from twin.perception.camera import CameraModel

DEPTH_UNITS_M = 0.001  # D400 default: 1 mm per z16 count


def camera_model(intr: rs.intrinsics, T_base_cam: np.ndarray, name: str = "realsense") -> CameraModel:
    """A `CameraModel` from librealsense intrinsics (pinhole only)."""
    if any(abs(c) > 1e-9 for c in intr.coeffs):
        raise UsageError(f"camera stream has distortion {list(intr.coeffs)}; an undistorted (pinhole) stream is "
                         "needed (align depth to a rectified stream)")
    return CameraModel(intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy, np.asarray(T_base_cam), name)


def frame_to_depth(frame: rs.depth_frame, depth_scale: float, T_base_cam: np.ndarray) -> tuple[np.ndarray, CameraModel]:
    """Depth (m, NaN = no data) and camera model of one librealsense depth frame."""
    raw = np.asanyarray(frame.get_data())
    depth = raw.astype(np.float32) * np.float32(depth_scale)
    depth[raw == 0] = np.nan
    intr = frame.profile.as_video_stream_profile().get_intrinsics()
    return depth, camera_model(intr, T_base_cam)


class RealSenseSource:
    """A RealSense camera; ``read()`` returns one aligned depth frame (see the module docstring)."""

    def __init__(self, T_base_cam: np.ndarray, width: int = 640, height: int = 480, fps: int = 30,
                 serial: str | None = None, timeout_s: float = 5.0) -> None:
        self.T_base_cam, self.size, self.fps, self.serial = T_base_cam, (width, height), fps, serial
        self.timeout_ms = int(timeout_s * 1000)
        self._pipe: rs.pipeline | None = None
        self._align = rs.align(rs.stream.color)
        self.depth_scale = DEPTH_UNITS_M

    def start(self) -> RealSenseSource:
        if len(rs.context().query_devices()) == 0:
            raise UsageError("no RealSense camera found (USB 3 cable? permissions?); use --camera twin without one")
        cfg = rs.config()
        if self.serial:
            cfg.enable_device(self.serial)
        w, h = self.size
        cfg.enable_stream(rs.stream.depth, w, h, rs.format.z16, self.fps)
        cfg.enable_stream(rs.stream.color, w, h, rs.format.rgb8, self.fps)
        self._pipe = rs.pipeline()
        try:
            profile = self._pipe.start(cfg)
        except RuntimeError as exc:
            raise UsageError(f"cannot start the RealSense streams {w}x{h}@{self.fps}: {exc}") from None
        self.depth_scale = profile.get_device().first_depth_sensor().get_depth_scale()
        return self

    def read(self) -> tuple[np.ndarray, CameraModel]:
        if self._pipe is None:
            raise UsageError("RealSenseSource is not started")
        try:
            frames = self._pipe.wait_for_frames(self.timeout_ms)
        except RuntimeError as exc:
            raise ConnectionError(f"RealSense: no frames within {self.timeout_ms} ms ({exc})") from None
        depth = self._align.process(frames).get_depth_frame()
        return frame_to_depth(depth, self.depth_scale, self.T_base_cam)

    def close(self) -> None:
        if self._pipe is not None:
            self._pipe.stop()
            self._pipe = None


class SoftwareRealSense:
    """Emulator of the RealSense data format on librealsense's ``software_device`` (no camera)."""

    def __init__(self, camera: CameraModel, fps: int = 30, depth_units: float = DEPTH_UNITS_M) -> None:
        self.camera, self.depth_units = camera, depth_units
        self.device = rs.software_device()
        self.sensor = self.device.add_sensor("Depth")
        intr = rs.intrinsics()
        intr.width, intr.height = camera.width, camera.height
        intr.fx, intr.fy, intr.ppx, intr.ppy = camera.fx, camera.fy, camera.cx, camera.cy
        intr.model, intr.coeffs = rs.distortion.brown_conrady, [0.0] * 5
        stream = rs.video_stream()
        stream.type, stream.index, stream.uid = rs.stream.depth, 0, 0
        stream.width, stream.height, stream.fps = camera.width, camera.height, fps
        stream.bpp, stream.fmt, stream.intrinsics = 2, rs.format.z16, intr
        self.profile = self.sensor.add_video_stream(stream)
        self.sensor.add_read_only_option(rs.option.depth_units, depth_units)
        self.syncer = rs.syncer()
        self.sensor.open(self.profile)
        self.sensor.start(self.syncer)
        self._n = 0

    def inject(self, depth_m: np.ndarray) -> None:
        """Push one depth image (m, NaN = no data) as a z16 frame."""
        d = np.asarray(depth_m, dtype=np.float64)
        if d.shape != (self.camera.height, self.camera.width):
            raise UsageError(f"depth must be {self.camera.height}x{self.camera.width}, got {d.shape}")
        counts = np.where(np.isfinite(d) & (d > 0), np.round(d / self.depth_units), 0)
        self._pixels = np.ascontiguousarray(np.clip(counts, 0, 65535).astype(np.uint16))
        f = rs.software_video_frame()
        f.pixels, f.stride, f.bpp = self._pixels, 2 * self.camera.width, 2
        f.timestamp, f.domain, f.frame_number = self._n * 33.3, rs.timestamp_domain.hardware_clock, self._n
        f.depth_units, f.profile = self.depth_units, self.profile.as_video_stream_profile()
        self._n += 1
        self.sensor.on_video_frame(f)

    def read(self, timeout_ms: int = 2000) -> tuple[np.ndarray, CameraModel]:
        frames = self.syncer.wait_for_frames(timeout_ms)
        return frame_to_depth(frames.get_depth_frame(), self.depth_units, self.camera.T_base_cam)

    def close(self) -> None:
        self.sensor.stop()
        self.sensor.close()

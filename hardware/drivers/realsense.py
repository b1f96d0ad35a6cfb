"""Depth from an Intel RealSense (pyrealsense2), as the `twin.perception.camera` conventions want it.

`RealSenseSource` streams depth (z16) and colour, aligns depth to the colour camera
(`rs.align`), and returns ``(depth, camera)``: depth in metres (float32, NaN where the device
reports 0 = no data), ``camera`` a `twin.perception.camera.CameraModel` built from the aligned frame's
intrinsics (``fx, fy, ppx, ppy``: librealsense's pixel centres are at integer coordinates, as
OpenCV's) and the calibrated ``T_base_cam`` (`hardware.drivers.calibration`). Distortion: the D400
depth/colour streams report Brown–Conrady with zero coefficients; a stream with non-zero
coefficients is refused (perception assumes a pinhole).

The colour image of the same frameset (RGB, (H, W, 3) uint8, aligned to the depth: the depth
was aligned to it) is kept and returned by ``colour()`` — what the target-by-colour step
(`twin.perception.target`) reads on a real cell (`hardware.episode.world.CameraWorld`).

`SoftwareRealSense` is an *emulator of the data format*: a librealsense ``software_device``
with a depth (z16) and a colour (rgb8) stream of given intrinsics, into which images (e.g.
rendered by the twin) are injected as frames (``depth_units`` m per count); reading goes through
the same librealsense frame path (frame queues per stream, `depth_frame` / `video_frame`, stream
intrinsics, `frame_to_depth`, `frame_to_rgb`) as a real camera. No device is needed.
"""

from __future__ import annotations

import numpy as np
import pyrealsense2 as rs

from twin.errors import LinkError, UsageError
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


def frame_to_rgb(frame: rs.video_frame) -> np.ndarray:
    """The RGB image (H, W, 3) uint8 of one librealsense rgb8 colour frame (a copy)."""
    rgb = np.asanyarray(frame.get_data())
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise UsageError(f"colour frame must be rgb8 (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    return np.array(rgb, copy=True)


def _colour_of(last: np.ndarray | None) -> np.ndarray:
    if last is None:
        raise UsageError("no colour frame yet: read() a frameset with a colour stream first")
    return last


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
            raise LinkError(f"RealSense: no frames within {self.timeout_ms} ms ({exc})") from None
        aligned = self._align.process(frames)
        colour = aligned.get_color_frame()
        self.last_rgb = frame_to_rgb(colour) if colour else None
        return frame_to_depth(aligned.get_depth_frame(), self.depth_scale, self.T_base_cam)

    last_rgb: np.ndarray | None = None

    def colour(self) -> np.ndarray:
        """RGB (H, W, 3) uint8 of the frameset the last `read` returned (aligned to its depth)."""
        return _colour_of(self.last_rgb)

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
        self.colour_sensor = self.device.add_sensor("Color")
        intr = rs.intrinsics()
        intr.width, intr.height = camera.width, camera.height
        intr.fx, intr.fy, intr.ppx, intr.ppy = camera.fx, camera.fy, camera.cx, camera.cy
        intr.model, intr.coeffs = rs.distortion.brown_conrady, [0.0] * 5
        self.profile = self.sensor.add_video_stream(self._stream(rs.stream.depth, rs.format.z16, 2, 0, fps, intr))
        self.colour_profile = self.colour_sensor.add_video_stream(
            self._stream(rs.stream.color, rs.format.rgb8, 3, 1, fps, intr))
        self.sensor.add_read_only_option(rs.option.depth_units, depth_units)
        self.queue, self.colour_queue = rs.frame_queue(2, True), rs.frame_queue(2, True)
        for sensor, profile, queue in ((self.sensor, self.profile, self.queue),
                                       (self.colour_sensor, self.colour_profile, self.colour_queue)):
            sensor.open(profile)
            sensor.start(queue)
        self._n = 0
        self._keep: list[np.ndarray] = []  # librealsense reads the pixels after on_video_frame returns
        self.last_rgb: np.ndarray | None = None

    def _stream(self, kind: rs.stream, fmt: rs.format, bpp: int, uid: int, fps: int,
                intr: rs.intrinsics) -> rs.video_stream:
        s = rs.video_stream()
        s.type, s.index, s.uid = kind, 0, uid
        s.width, s.height, s.fps = self.camera.width, self.camera.height, fps
        s.bpp, s.fmt, s.intrinsics = bpp, fmt, intr
        return s

    def inject(self, depth_m: np.ndarray, rgb: np.ndarray | None = None) -> None:
        """Push one depth image (m, NaN = no data) as a z16 frame and, when given, the colour image
        (H, W, 3) uint8 of the same instant as an rgb8 frame (same frame number and timestamp)."""
        d = np.asarray(depth_m, dtype=np.float64)
        shape = (self.camera.height, self.camera.width)
        if d.shape != shape:
            raise UsageError(f"depth must be {shape[0]}x{shape[1]}, got {d.shape}")
        if rgb is not None and (np.shape(rgb) != (*shape, 3) or np.asarray(rgb).dtype != np.uint8):
            raise UsageError(f"rgb must be {shape[0]}x{shape[1]}x3 uint8, got {np.shape(rgb)}")
        counts = np.where(np.isfinite(d) & (d > 0), np.round(d / self.depth_units), 0)
        frames = [(self.profile, np.ascontiguousarray(np.clip(counts, 0, 65535).astype(np.uint16)), 2)]
        if rgb is not None:
            frames.append((self.colour_profile, np.ascontiguousarray(rgb), 3))
        self._keep = [pix for _, pix, _ in frames]
        for (profile, pixels, bpp), sensor in zip(frames, (self.sensor, self.colour_sensor), strict=False):
            f = rs.software_video_frame()
            f.pixels, f.stride, f.bpp = pixels, bpp * self.camera.width, bpp
            f.timestamp, f.domain, f.frame_number = self._n * 33.3, rs.timestamp_domain.hardware_clock, self._n
            f.profile = profile.as_video_stream_profile()
            if bpp == 2:
                f.depth_units = self.depth_units
            sensor.on_video_frame(f)
        self._n += 1
        self._with_colour = rgb is not None

    def read(self, timeout_ms: int = 2000) -> tuple[np.ndarray, CameraModel]:
        """The injected depth (and the colour injected with it, kept for `colour`)."""
        depth = self.queue.wait_for_frame(timeout_ms).as_depth_frame()
        self.last_rgb = frame_to_rgb(self.colour_queue.wait_for_frame(timeout_ms).as_video_frame()) \
            if self._with_colour else None
        return frame_to_depth(depth, self.depth_units, self.camera.T_base_cam)

    _with_colour = False

    def colour(self) -> np.ndarray:
        """RGB (H, W, 3) uint8 injected with the depth the last `read` returned."""
        return _colour_of(self.last_rgb)

    def close(self) -> None:
        for sensor in (self.sensor, self.colour_sensor):
            sensor.stop()
            sensor.close()

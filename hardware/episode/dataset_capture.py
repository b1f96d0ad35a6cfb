"""A cell episode's frames for a dataset, from what the robot side measured (`clutternav run --dataset`).

`CellFrames` is the `twin.dataset.capture.FrameSource` of an emulated or real cell. A thread
keeps one frame every ``1/fps`` s of robot time (a wall period of ``1/(fps·time_scale)``,
``time_scale`` the cell's real-time factor: the emulator's ``--realtime-factor``, 1 on a real
cell), from the robot's own readings only — the same features as a twin episode's
(`twin.dataset.frames`), so one reader and one loader serve both:

* ``observation.state`` (7): RTDE ``actual_q`` (rad, UR order shoulder_pan … wrist_3) and the
  3F's finger A position (Modbus status gPOA / 255, 1 closed);
* ``action`` (7): RTDE ``target_q`` (rad: the controller's own commanded joints at that
  instant) and the finger A position request (gPRA, the echo of rPRA, / 255);
* ``observation.gripper`` (3): gPOA / 255, gPRA / 255, the 3F's own object detection (gDTx:
  two fingers stopped on contact while closing, 0/1);
* ``observation.depth`` (H, W) uint16 mm and ``observation.images.overhead`` (H, W, 3) uint8:
  the images the cell's camera delivered to the *last observation* (sample and hold: the world
  reads its camera when the episode observes, not at the frame rate), resized to
  `twin.dataset.frames.IMAGE_HW` by `resize_nearest` (one index map, the same for every frame).
  Depth is along the optical axis, NaN (no return) → 0. A camera without a colour stream (the
  emulator's serves depth only) gives black colour frames, and the episode's meta says
  ``colour: false``; frames before the first observation have no image (zeros) either;
* ``observation.sim_time``: robot time since the episode's start (s), measured; LeRobot's
  ``timestamp`` stays ``k / fps``.

A read that fails (a lost link) ends the sampling; the frames up to then are kept and the
error is in ``error``. Nothing here reads the world's truth: the images are the camera's, the
state the controller's and the gripper's.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from twin.dataset.frames import IMAGE_HW, Frames, depth_mm, frame_row
from twin.errors import DataError
from twin.robot.interface import GripperStatus

__all__ = ["CellFrames", "Images", "depth_mm", "frame_row", "resize_nearest"]  # depth_mm, frame_row: twin's, shared

Images = tuple[np.ndarray | None, np.ndarray | None]  # depth (m, NaN = no return), colour RGB uint8


def resize_nearest(img: np.ndarray, hw: tuple[int, int] = IMAGE_HW) -> np.ndarray:
    """``img`` (H, W, ...) sampled to ``hw`` at the nearest source pixel of each target pixel's
    centre: row ``i`` ← ``floor((i + 0.5)·H/h)`` (likewise the columns). Nearest, not an average:
    a depth value is never blended across an object's edge."""
    h, w = hw
    rows = np.minimum(((np.arange(h) + 0.5) * img.shape[0] / h).astype(int), img.shape[0] - 1)
    cols = np.minimum(((np.arange(w) + 0.5) * img.shape[1] / w).astype(int), img.shape[1] - 1)
    return np.ascontiguousarray(img[rows][:, cols])


class CellFrames:
    """`twin.dataset.capture.FrameSource` of a cell (see the module docstring).

    Args:
        actual_q: the controller's measured joints (RTDE ``actual_q``, rad).
        target_q: the controller's commanded joints (RTDE ``target_q``, rad).
        gripper_status: one Modbus status read of the 3F (thread-safe: `Robotiq3F` locks).
        images: the images the camera delivered to the last observation (`Images`).
        fps: frames per second of robot time.
        time_scale: robot seconds per wall second.
        colour: whether the camera has a colour stream (the episode's meta ``colour``).
    """

    def __init__(self, actual_q: Callable[[], np.ndarray], target_q: Callable[[], np.ndarray],
                 gripper_status: Callable[[], GripperStatus], images: Callable[[], Images], fps: float = 2.0,
                 time_scale: float = 1.0, colour: bool = True, hw: tuple[int, int] = IMAGE_HW) -> None:
        if not (np.isfinite(fps) and 0.1 <= fps <= 50.0):
            raise DataError(f"frame rate must be in [0.1, 50] frames per second of robot time, got {fps}")
        self.actual_q, self.target_q, self.gripper_status, self.images = actual_q, target_q, gripper_status, images
        self.fps, self.time_scale, self.colour, self.hw = fps, max(float(time_scale), 1e-3), colour, hw
        self.error: str | None = None
        self.busy_s = 0.0  # wall s spent reading and holding (the capture's own cost; benchmarks/bench_run_dataset.py)
        self._rows: list[tuple[Any, ...]] = []
        self._held = (np.zeros(hw, np.uint16), np.zeros((*hw, 3), np.uint8))
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = 0.0

    def observed(self, obs: Any = None, cloud: Any = None) -> None:
        """`hardware.episode.cell_env.CellEnv`'s ``on_observe``: hold the images just delivered."""
        t0 = time.perf_counter()
        depth, rgb = self.images()
        if depth is not None:
            held = (depth_mm(resize_nearest(depth, self.hw)), np.zeros((*self.hw, 3), np.uint8) if rgb is None
                    else resize_nearest(rgb, self.hw).astype(np.uint8))
            with self._lock:
                self._held = held
        self.busy_s += time.perf_counter() - t0

    def start(self, env: Any) -> dict[str, Any]:
        """The first frame now (the episode just observed), then the sampling thread."""
        self._t0 = time.perf_counter()
        self._sample()
        self._thread = threading.Thread(target=self._loop, name="dataset-frames", daemon=True)
        self._thread.start()
        names = getattr(env.world, "names", [])
        return {"colour": self.colour, **({"objects": len(names)} if names else {})}

    def _loop(self) -> None:
        period = 1.0 / (self.fps * self.time_scale)  # wall s
        k = 1
        while not self._stop.wait(max(0.0, self._t0 + k * period - time.perf_counter())):
            try:
                self._sample()
            except Exception as exc:  # a lost link: the episode reports it; the frames so far are kept
                self.error = " ".join(str(exc).split())
                return
            k += 1

    def _sample(self) -> None:
        now = time.perf_counter()
        state, action, grip = frame_row(self.actual_q(), self.target_q(), self.gripper_status())
        with self._lock:
            depth, rgb = self._held
            self._rows.append((state, action, grip, rgb, depth, np.float64((now - self._t0) * self.time_scale)))
            self.busy_s += time.perf_counter() - now

    def count(self) -> int:
        with self._lock:
            return len(self._rows)

    def stop(self, env: Any = None) -> Frames:
        """Stop the thread; every frame kept."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        with self._lock:
            rows = list(self._rows)
        st, act, grip, rgb, depth, t = (np.stack(c) for c in zip(*rows, strict=True))
        return Frames(st, act, grip, rgb, depth, t.astype(float))

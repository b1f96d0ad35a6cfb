"""`FrameSampler`: the robot's frames of an episode at a fixed rate of robot time.

A scene controller (``scene.controllers``: called with the sim time ``t`` before every physics
step) that, every ``1/fps`` s of sim time, keeps one frame:

* ``observation.state`` (7,): the arm's measured joints q (rad, UR order shoulder_pan …
  wrist_3) and the gripper's finger A position (0–1, 1 closed);
* ``action`` (7,): what was commanded at that instant — the arm's servo target ``q_cmd`` (rad)
  and the gripper's position request (0–1);
* ``observation.gripper`` (3,): finger A position, its request (0–1) and whether the gripper's
  own object detection reports a held object (0/1);
* ``observation.images.overhead`` (H, W, 3) uint8: the overhead camera's colour image and
  ``observation.depth`` (H, W) uint16: its depth along the optical axis in millimetres
  (0 = no return; MuJoCo's depth buffer linearised by `mujoco.Renderer`).

Frames are kept in order of robot time; the time of frame k is ``k / fps`` from the episode's
start (LeRobot's convention), ``sim_time`` the twin's own clock. A restored snapshot (time going
back) would interleave an imagined future with the real one, so a sampler refuses it (`DataError`):
prediction on snapshots and lookahead do not record.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from twin.errors import DataError

CAMERA = "overhead"
IMAGE_HW = (48, 64)  # pixels, height × width: small enough for a dataset in the repository
STATE_NAMES = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3", "gripper")
GRIPPER_NAMES = ("finger_a", "finger_a_request", "object_held")
DEPTH_MAX_MM = 65535


def depth_mm(depth_m: np.ndarray) -> np.ndarray:
    """Depth in metres (NaN / inf = no return) as uint16 millimetres (0 = no return)."""
    mm = np.round(np.nan_to_num(np.asarray(depth_m, np.float64), nan=0.0, posinf=0.0, neginf=0.0) * 1000.0)
    return np.clip(mm, 0, DEPTH_MAX_MM).astype(np.uint16)


def frame_row(q: np.ndarray, q_target: np.ndarray, st: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(state, action, gripper)`` of one frame from the arm's measured and commanded joints
    (rad) and a `twin.robot.interface.GripperStatus` (finger A, its request, object held)."""
    finger, request = st.position[0] / 255.0, st.position_request[0] / 255.0
    return (np.append(np.asarray(q, np.float32), finger).astype(np.float32),
            np.append(np.asarray(q_target, np.float32), request).astype(np.float32),
            np.array([finger, request, float(st.object_held)], np.float32))


@dataclass
class Frames:
    """The frames of one episode (K frames): ``state``, ``action`` (K, 7) float32, ``gripper``
    (K, 3) float32, ``rgb`` (K, H, W, 3) uint8, ``depth_mm`` (K, H, W) uint16, ``sim_time`` (K,)
    float64 s."""

    state: np.ndarray
    action: np.ndarray
    gripper: np.ndarray
    rgb: np.ndarray
    depth_mm: np.ndarray
    sim_time: np.ndarray

    def __len__(self) -> int:
        return len(self.state)


@dataclass
class FrameSampler:
    """Samples the frames of ``arm`` / ``gripper`` on ``scene`` (see the module docstring)."""

    scene: Any
    arm: Any
    gripper: Any
    fps: float = 2.0
    hw: tuple[int, int] = IMAGE_HW
    _rows: list[tuple[Any, ...]] = field(default_factory=list)
    _next_t: float | None = None
    _renderer: Any = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.fps) and 0.1 <= self.fps <= 50.0):
            raise DataError(f"frame rate must be in [0.1, 50] frames per second of robot time, got {self.fps}")
        self._renderer = mujoco.Renderer(self.scene.model, *self.hw)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __call__(self, t: float) -> None:
        if self._next_t is None:
            self._next_t = t
        if self._rows and t + 1e-9 < float(self._rows[-1][-1]):
            raise DataError("the scene's clock went back (a snapshot restored while recording frames): prediction "
                            "on snapshots and lookahead cannot be recorded; drop --predict snapshot or the dataset")
        if t + 1e-9 >= self._next_t:
            self.sample(t)
            self._next_t += 1.0 / self.fps

    def sample(self, t: float) -> None:
        """Keep one frame now (the controller calls it on its period)."""
        row = frame_row(self.arm.actual_q(), self.arm.q_cmd, self.gripper.status())
        r = self._renderer
        r.update_scene(self.scene.data, camera=CAMERA)
        rgb = r.render().copy()
        r.enable_depth_rendering()
        depth = r.render().copy()
        r.disable_depth_rendering()
        self._rows.append((*row, rgb, depth_mm(depth), np.float64(t)))

    def frames(self) -> Frames:
        """Everything sampled so far."""
        h, w = self.hw
        if not self._rows:
            return Frames(np.zeros((0, 7), np.float32), np.zeros((0, 7), np.float32), np.zeros((0, 3), np.float32),
                          np.zeros((0, h, w, 3), np.uint8), np.zeros((0, h, w), np.uint16), np.zeros(0))
        st, act, grip, rgb, depth, t = (np.stack(c) for c in zip(*self._rows, strict=True))
        return Frames(st, act, grip, rgb, depth, t.astype(float))

    def count(self) -> int:
        return len(self._rows)

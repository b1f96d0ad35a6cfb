"""The two hardware worlds of `twin.rl.world.World`: the emulated cell and the camera cell.

* `EmulatedWorld`: the twin served as hardware, seen through its world-state service
  (`hardware.emulate.twin_state`) — true boxes, object names, the target, whether the pile is at
  rest, and depth frames of the twin's overhead camera. Its truth scores (positions, the removal
  confirmed by the object leaving the cell into the bin) and, in truth mode only, is what the
  robot observes and tracks a lift on.
* `CameraWorld`: a real cell, a depth camera only (`hardware.drivers.realsense.RealSenseSource`)
  and its calibration: no truth. Detections keep identities across observations
  (`hardware.episode.identity`, names ``obj_<id>``), so disturbance is measured per physical
  object on perceived centroids, and a removal is confirmed by the camera: the object gone from
  the pile region (and, with the bin in view, seen arriving there: `hardware.episode.bin_check`).

Both observe with the twin's own builders (`twin.rl.observe`): ``truth`` slots are the scenario's
objects in scene order; ``perception`` slots are the detections of `twin.perception.perceive` on
the depth frame, the robot's own points dropped first by the twin's self-filter posed at the
measured joints (``robot_q``), the target found by colour when the world gives a colour frame.
The in-process twin (`twin.rl.world.SimWorld`) is the third world (``clutternav run --dry-run``).
"""

from __future__ import annotations

from hardware.episode.camera_world import CameraWorld
from hardware.episode.cell_world import DepthSource, Frame, HardwareWorld
from hardware.episode.emulated_world import EmulatedWorld

__all__ = ["CameraWorld", "DepthSource", "EmulatedWorld", "Frame", "HardwareWorld"]

"""ClutterNav digital twin: MuJoCo UR5e + Robotiq 3F removing objects from dense clutter."""

import os as _os

# Offscreen rendering (the overhead depth camera) on headless machines; a user's own choice wins.
_os.environ.setdefault("MUJOCO_GL", "egl")

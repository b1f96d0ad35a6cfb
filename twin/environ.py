"""The environment variables the commands read, checked once at start-up (before any import
that would trip over them): a malformed value is one line naming the variable and what is
allowed, exit code 2, instead of a traceback from deep inside a library.

* ``MUJOCO_GL`` — MuJoCo's and dm_control's OpenGL back-end: ``egl`` (the default set by the
  CLI: headless rendering on the GPU or Mesa), ``osmesa`` (software) or ``glfw`` (a window;
  needs a display). Anything else makes MuJoCo's renderer raise on import.
* ``CLUTTERNAV_MIN_FREE_BYTES`` — the room an output folder must have (`twin.io.min_free_bytes`).
"""

from __future__ import annotations

import os

from twin.errors import UsageError
from twin.io import min_free_bytes

GL_BACKENDS = ("egl", "osmesa", "glfw")  # what both mujoco and dm_control accept on Linux


def check_environment() -> None:
    """Refuse a malformed ``MUJOCO_GL`` or ``CLUTTERNAV_MIN_FREE_BYTES`` (`UsageError`)."""
    gl = os.environ.get("MUJOCO_GL", "egl")
    if gl.strip().lower() not in GL_BACKENDS:
        raise UsageError(f"environment variable MUJOCO_GL={gl[:40]!r} names no OpenGL back-end; allowed: "
                         f"{', '.join(GL_BACKENDS)} (unset: egl)")
    min_free_bytes()

"""Where the MJCF assets live and how they are loaded, with errors a user can act on.

The assets folder is ``<repo>/assets`` (next to the packages); set ``CLUTTERNAV_ASSETS`` to use
another copy.
"""

from __future__ import annotations

import os
from pathlib import Path

from dm_control import mjcf

from twin.errors import UsageError

ASSET_FILES: dict[str, str] = {
    "ur5e": "ur5e/ur5e.xml",
    "robotiq_3f": "robotiq_3f/robotiq_3f.xml",
    "workcell": "workcell/workcell.xml",
}


def assets_dir() -> Path:
    """The folder holding ``ur5e/``, ``robotiq_3f/`` and ``workcell/``."""
    env = os.environ.get("CLUTTERNAV_ASSETS")
    return Path(env) if env else Path(__file__).resolve().parents[2] / "assets"


def asset_path(name: str) -> Path:
    """Path of a named asset file; `UsageError` if the name is unknown or the file missing."""
    if name not in ASSET_FILES:
        raise UsageError(f"unknown asset {name!r}; known: {', '.join(sorted(ASSET_FILES))}")
    path = assets_dir() / ASSET_FILES[name]
    if not path.is_file():
        raise UsageError(f"asset file {path} is missing (set CLUTTERNAV_ASSETS to the assets folder)")
    return path


def load_mjcf(name: str) -> mjcf.RootElement:
    """Parse a named asset with PyMJCF; a malformed file becomes a one-line `UsageError`."""
    path = asset_path(name)
    try:
        return mjcf.from_path(str(path))
    except Exception as exc:  # dm_control raises several types for bad XML / schema errors
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise UsageError(f"asset file {path} is malformed: {first}") from None

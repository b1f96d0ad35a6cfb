"""Optional packages in the tests: skipped on a laptop without them, required in CI.

`require` is `pytest.importorskip`, except when ``CI`` is set (``.ci/run`` sets it): the set-up
installs every extra there (ur_rtde, pymodbus, pyrealsense2, coacd, ray), so a package that is
missing means a broken install, and it must fail the run instead of turning into green skips.
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType

import pytest


def in_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() in {"1", "true", "yes"}


def require(module: str) -> ModuleType:
    """Import ``module``; outside CI a missing module skips the test (module) that needs it."""
    if in_ci():
        return importlib.import_module(module)
    return pytest.importorskip(module)

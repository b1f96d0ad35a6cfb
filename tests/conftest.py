"""Shared fixtures: offscreen rendering and settled scenarios cached per test session."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest

from twin.sim.scenarios import Scenario, make_scenario

_CACHE: dict[tuple, Scenario] = {}


@pytest.fixture(scope="session")
def scenario_factory():
    """Return settled scenarios (cached): call as ``factory(name, seed, with_robot=False)``.
    Tests must not mutate a cached scene unless they snapshot/restore it."""

    def get(name: str, seed: int = 0, with_robot: bool = False, **kw) -> Scenario:
        key = (name, seed, with_robot, tuple(sorted(kw.items())))
        if key not in _CACHE:
            _CACHE[key] = make_scenario(name, seed, with_robot=with_robot, **kw)
        return _CACHE[key]

    return get


@pytest.fixture
def strict_rerun():
    """Make Rerun raise on malformed data instead of only warning (the recording tests use it)."""
    import rerun as rr

    before = rr.strict_mode()
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(before)

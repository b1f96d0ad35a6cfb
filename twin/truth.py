"""The no-truth guarantee, enforced: ground truth is read only to score (and to draw).

"Perception means perception": in perception mode nothing the robot side uses may come from the
simulator's truth. Objects that hold a world's truth (`twin.sim.scene.Scene`'s object poses, the
emulated cell's world-state client) carry a ``truth_forbidden`` flag; while it is set, their
truth accessors raise `TruthLeak` unless the caller is inside `scoring()` — the block that
measures a removal, links a detection to the object it saw for the metrics, or draws the truth
next to the detections. `forbidden(*holders)` sets the flag for the length of a block; an
episode in perception mode runs inside it (`twin.rl.episode.run_episode`), so a leak fails at
once instead of silently helping the robot.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from contextvars import ContextVar
from typing import Any

_SCORING: ContextVar[int] = ContextVar("scoring", default=0)


class TruthLeak(RuntimeError):
    """Ground truth was read on the robot side while it was forbidden (a bug, not bad input)."""


@contextlib.contextmanager
def scoring() -> Iterator[None]:
    """The block may read truth (scoring, metrics, drawing); nestable."""
    token = _SCORING.set(_SCORING.get() + 1)
    try:
        yield
    finally:
        _SCORING.reset(token)


def check(holder: Any, what: str) -> None:
    """Raise `TruthLeak` when ``holder`` forbids its truth and no `scoring` block is open.

    :param holder: the object whose truth is read (has a ``truth_forbidden`` attribute).
    :param what: the accessor, for the message.
    """
    if getattr(holder, "truth_forbidden", False) and not _SCORING.get():
        raise TruthLeak(f"ground truth read on the robot side ({what}) in perception mode; "
                        "truth may only score (twin.truth.scoring)")


@contextlib.contextmanager
def forbidden(*holders: Any) -> Iterator[None]:
    """Forbid the truth of every holder (None entries skipped) for the block, then restore."""
    held = [h for h in holders if h is not None]
    before = [bool(getattr(h, "truth_forbidden", False)) for h in held]
    for h in held:
        h.truth_forbidden = True
    try:
        yield
    finally:
        for h, b in zip(held, before, strict=True):
            h.truth_forbidden = b

"""Waiting for state that arrives over a stream, bounded by a count of polls, not by a race.

A test that reads what another process publishes (the RTDE state stream, a Modbus status) must
not assume the update is already there when a command returns: on a busy machine it may be a
few cycles late. `until` re-reads up to ``polls`` times (``every`` seconds apart) and returns
as soon as the condition holds; the bound is a ceiling on work, never the thing asserted.
"""

from __future__ import annotations

import time
from collections.abc import Callable


def until(condition: Callable[[], bool], polls: int = 2000, every: float = 0.005) -> bool:
    """True as soon as ``condition()`` holds, False after ``polls`` reads that all failed."""
    for _ in range(polls):
        if condition():
            return True
        time.sleep(every)
    return bool(condition())

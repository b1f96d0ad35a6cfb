"""The library's error family: one base, four kinds; exit codes are the CLI's business only.

Library code (geometry, robot, drivers, emulators, files) raises the kind that says what went
wrong; nothing below `twin.cli` decides how a process ends. `twin.cli` maps every kind to one
line on stderr and an exit code (`twin.cli.EXIT_CODES`).

* `ClutterNavError` — the base: every error the library raises on purpose (the CLI catches it).
* `UsageError` (alias `BadArgument`) — a bad argument: the message says what was wrong and what
  is allowed. Kept under its old name: code that raises or catches ``UsageError`` keeps working.
* `MotionRejected` — a motion command refused before anything moved (a bad pose, speed or force,
  outside the safety envelope, an obstacle set the planner cannot plan in).
* `LinkError` — a protocol or link failure: a peer that does not answer, a refused handshake, a
  link lost mid-episode. Also a `ConnectionError`, so socket-level handlers still see it.
* `DataError` — a file or data stream in the wrong format (a calibration file, a ur_rtde CSV, a
  critic file, a mesh).
"""

from __future__ import annotations


class ClutterNavError(Exception):
    """Base of the library's errors (see the module docstring)."""


class UsageError(ClutterNavError, ValueError):
    """A bad argument from a caller: the message says what was wrong and what is allowed."""


BadArgument = UsageError


class MotionRejected(ClutterNavError, ValueError):
    """A command was refused before anything moved (bad argument, outside the envelope)."""


class LinkError(ClutterNavError, ConnectionError):
    """A protocol or link failure: a peer that does not answer, a handshake refused, a lost link."""


class DataError(ClutterNavError, ValueError):
    """A file or data stream in the wrong format: what was read, and what was expected."""

"""Standard output that can fail: one writer for the ``--json`` records, and the rules for a
stdout that stopped taking bytes.

* A closed pipe (``clutternav eval --json … | head -1``: the reader went away) ends the command
  quietly with exit code 0, as Unix tools do: the work is done, the files are written, only the
  reader stopped listening (`StdoutClosed`, raised by `write_record` and, inside `guarded`,
  by every print).
* Any other write error (a full device, e.g. stdout redirected to ``/dev/full``) is one line
  on stderr and exit code 2 (`UsageError`), saying that the files already written are complete
  (they were renamed into place before the record was printed).

Either way stdout is then pointed at ``/dev/null`` (`silence`), so the interpreter's final flush
does not add "Exception ignored" lines to stderr.
"""

from __future__ import annotations

import errno
import json
import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from twin.errors import UsageError


class StdoutClosed(Exception):  # a condition, not an error: the CLI exits 0
    """The reader of stdout went away (a closed pipe)."""


def silence() -> None:
    """Point file descriptor 1 at /dev/null: later writes and the exit's flush go nowhere."""
    try:
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)
    except (OSError, ValueError, AttributeError):  # stdout replaced (tests) or already closed
        pass


def failure(exc: OSError) -> UsageError:
    """The one line for a stdout write that failed other than by a closed pipe."""
    reason = "no space left on the device" if exc.errno in (errno.ENOSPC, errno.EDQUOT) else (
        exc.strerror or type(exc).__name__)
    return UsageError(f"cannot write the result record to stdout: {reason} (the files already written are "
                      "complete)")


def write_record(data: Any, indent: int = 2) -> None:
    """Print ``data`` as indented JSON on stdout and flush it (the ``--json`` record).

    :param data: a JSON-able value; ``indent`` the JSON's indentation.
    :raises StdoutClosed: the reader of stdout went away.
    :raises UsageError: any other write error (a full device).
    """
    _write(json.dumps(data, indent=indent) + "\n")


def print_record(data: Any, indent: int = 2) -> None:
    """`write_record` for a script that is not a `clutternav` command (the benchmarks): a closed
    pipe exits 0 quietly, a failed write prints its one line and exits 2."""
    _script_write(lambda: write_record(data, indent))


def print_text(text: str) -> None:
    """`print_record` for text a script prints (a table): a closed pipe exits 0 quietly, a failed
    write prints its one line and exits 2."""
    _script_write(lambda: _write(text if text.endswith("\n") else text + "\n"))


def _script_write(write: Callable[[], None]) -> None:
    """A script's write: a closed pipe exits 0 quietly, a failed write is one line and exit 2."""
    try:
        write()
    except StdoutClosed:
        raise SystemExit(0) from None
    except UsageError as exc:
        print(f"{Path(sys.argv[0]).name}: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None


def flush() -> None:
    """Flush what the command printed for people, with `write_record`'s rules (a pipe or file is
    block-buffered: without this, its error would surface in the interpreter's exit)."""
    _write("")


def _write(text: str) -> None:
    out = sys.stdout if isinstance(sys.stdout, _Guarded) else _Guarded(sys.stdout)
    if text:
        out.write(text)
    out.flush()


def _checked(op: Callable[[], Any]) -> Any:
    """Run one write or flush of the real stdout: a closed pipe is `StdoutClosed`, another write
    error the one-line `UsageError` (stdout then points at /dev/null either way)."""
    try:
        return op()
    except BrokenPipeError:
        silence()
        raise StdoutClosed from None
    except OSError as exc:
        silence()
        raise failure(exc) from None


class _Guarded:
    """``sys.stdout`` while a command runs: every print (a table, a summary) follows the rules
    of `write_record` — a closed pipe is `StdoutClosed`, another write error a `UsageError`."""

    def __init__(self, inner: Any) -> None:
        self._inner = inner

    def _open(self) -> Any:
        """The real stdout; none (the process started with file descriptor 1 closed) is a failed write."""
        if self._inner is None:
            raise failure(OSError(errno.EBADF, "stdout is not open"))
        return self._inner

    def write(self, text: str) -> int:
        out = self._open()
        return int(_checked(lambda: out.write(text)))

    def flush(self) -> None:
        _checked(self._open().flush)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)


@contextmanager
def guarded() -> Iterator[None]:
    """Run the block with ``sys.stdout`` under the rules above (restored afterwards)."""
    inner = sys.stdout
    sys.stdout = _Guarded(inner)  # type: ignore[assignment]
    try:
        yield
    finally:
        sys.stdout = inner

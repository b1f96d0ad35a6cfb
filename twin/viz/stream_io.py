"""Bounded flushing of a Rerun file sink: a full disk must end a recording, not hang it.

Rerun writes ``.rrd`` files from a background thread; when a write fails (ENOSPC) the thread
stops and `RecordingStream.flush` without a timeout waits forever, as do ``disconnect`` and the
interpreter's exit. `flush_or_fail` flushes in short steps while the file still grows and
raises `UsageError` (naming the file and the free space) when it stops growing or the writer
died; `release` ends a stream without ever blocking on a dead writer.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from twin.errors import UsageError
from twin.io import mark_wedged

STEP_S = 1.0  # one flush attempt
FOOTER_ROOM = 64 << 10  # bytes free after the flush: room for the footer that disconnect writes
STALL_S = 5.0  # no growth of the file for this long while a flush is pending: the writer is stuck


def _free(folder: Path) -> int:
    try:
        st = os.statvfs(folder)
        return st.f_bavail * st.f_frsize
    except OSError:
        return -1


def _flush(stream: Any, tmp: Path) -> str | None:
    """Flush in steps of STEP_S while ``tmp`` grows; None when done, else why it failed."""
    size, since = -1, time.monotonic()
    while True:
        try:
            stream.flush(timeout_sec=STEP_S)
            return None
        except RuntimeError as exc:
            timed_out = "timed out" in str(exc).lower()
            now = tmp.stat().st_size if tmp.exists() else -1
            if timed_out and now != size:
                size, since = now, time.monotonic()  # still writing: a big flush, not a dead writer
                continue
            if timed_out and time.monotonic() - since < STALL_S:
                continue
            free = _free(tmp.parent)
            return "no space left on the device" if 0 <= free < (1 << 20) else " ".join(str(exc).split())


def flush_or_fail(stream: Any, tmp: Path, target: Path) -> None:
    """Flush ``stream`` (writing ``tmp``) within bounded time, or raise `UsageError`; on failure
    ``tmp`` is deleted and the stream is left alone (it is wedged)."""
    why = _flush(stream, tmp)
    if why is None and 0 <= _free(tmp.parent) < FOOTER_ROOM:
        why = "no space left on the device"  # the footer written by disconnect would not fit
    if why is not None:
        tmp.unlink(missing_ok=True)
        mark_wedged(str(target), stream)
        raise UsageError(f"cannot write recording {target}: {why}")


def release(stream: Any, tmp: Path) -> None:
    """End ``stream`` and delete ``tmp`` without blocking: a healthy writer is disconnected, a
    dead or stuck one is left to the process exit (see `twin.io.mark_wedged`)."""
    try:
        if _flush(stream, tmp) is None:
            stream.disconnect()
        else:
            mark_wedged(str(tmp), stream)
    finally:
        tmp.unlink(missing_ok=True)

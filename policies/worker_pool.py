"""A pool of worker processes with nothing shared but one pipe each: it always stops when told to.

`run_pool(workers, init, run, todo, on_result)` starts ``workers`` processes (forkserver), each
of which ignores SIGINT (a terminal's Ctrl-C reaches the whole process group; the parent alone
answers it), runs ``init(cfg)`` once and then answers one task at a time on its own pipe. The
parent keeps at most one task in flight per worker and waits on the pipes and the process
sentinels together (`multiprocessing.connection.wait`), so

* on Ctrl-C / SIGTERM (a `KeyboardInterrupt` in the parent) or any other error, every worker is
  terminated (SIGTERM, then SIGKILL after `STOP_GRACE_S`) and reaped; nothing waits on a lock or
  a queue a worker may hold. `multiprocessing.Pool` did: its ``terminate`` takes the task
  queue's read lock (held by a worker blocked reading it) and its task thread sends one stop
  sentinel per worker into a pipe nobody reads any more — a run that did not exit within 180 s
  of the Ctrl-C on a loaded machine;
* a worker that dies mid-task (killed, out of memory, a crash in C) ends the run with one line
  (`WorkerDied`) instead of waiting for its answer for ever.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Iterable
from multiprocessing.connection import Connection, wait
from typing import Any

from twin.errors import ClutterNavError

STOP_GRACE_S = 5.0  # s a terminated worker gets before SIGKILL


class WorkerDied(ClutterNavError):
    """A worker process ended while it ran a task (the records handed on so far are complete)."""


def _serve(conn: Connection, init: Callable[[Any], None], cfg: Any, run: Callable[[Any], Any]) -> None:
    """A worker's loop: ``init(cfg)``, then answer every task sent until None (or the pipe closes)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    init(cfg)
    while True:
        try:
            task = conn.recv()
        except EOFError:
            return
        if task is None:
            return
        conn.send(run(task))


def _send(conn: Connection, procs: dict[Connection, Any], task: Any) -> None:
    try:
        conn.send(task)
    except OSError:  # the worker is gone (its end of the pipe closed)
        p = procs[conn]
        p.join(STOP_GRACE_S)
        raise WorkerDied(f"worker process {p.pid} ended (exit code {p.exitcode}) before it took {task}") from None


def _stop(procs: Iterable[Any]) -> None:
    """Terminate and reap ``procs`` (SIGKILL for those still alive after `STOP_GRACE_S`)."""
    procs = list(procs)
    for p in procs:
        if p.exitcode is None:
            p.terminate()
    for p in procs:
        p.join(STOP_GRACE_S)
        if p.exitcode is None:
            p.kill()
            p.join()


def run_pool(workers: int, init: Callable[[Any], None], cfg: Any, run: Callable[[Any], Any], todo: list[Any],
             on_result: Callable[[Any], None]) -> None:
    """``run(task)`` for every task of ``todo`` on ``workers`` processes, each result handed to
    ``on_result`` as it arrives (in completion order). ``init`` and ``run`` must be picklable by
    reference (module-level functions)."""
    ctx: Any = mp.get_context("forkserver" if os.name == "posix" else "spawn")
    pending = list(reversed(todo))
    procs: dict[Connection, Any] = {}
    busy: dict[Connection, Any] = {}
    try:
        for _ in range(min(workers, len(todo))):
            parent, child = ctx.Pipe()
            p = ctx.Process(target=_serve, args=(child, init, cfg, run), daemon=True)
            p.start()
            child.close()
            procs[parent] = p
        for conn in procs:  # one task each to start with
            if pending:
                busy[conn] = pending.pop()
                _send(conn, procs, busy[conn])
        while busy:
            by_sentinel: dict[Any, Any] = {procs[c].sentinel: c for c in busy}
            for ready in wait([*busy, *by_sentinel]):
                conn = by_sentinel.get(ready, ready)
                if conn not in busy:
                    continue
                try:
                    result = conn.recv()
                except (EOFError, OSError):
                    p = procs[conn]
                    p.join(STOP_GRACE_S)
                    raise WorkerDied(f"worker process {p.pid} ended (exit code {p.exitcode}) while it ran "
                                     f"{busy[conn]}; the results before it are kept") from None
                del busy[conn]
                if pending:
                    busy[conn] = pending.pop()
                    _send(conn, procs, busy[conn])
                on_result(result)
        for conn in procs:
            _send(conn, procs, None)
        for p in procs.values():
            p.join(STOP_GRACE_S)
    finally:
        _stop(procs.values())
        for conn in procs:
            conn.close()

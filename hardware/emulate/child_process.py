"""Run a server object in a spawned child process and drive it over a pipe.

ur_rtde's Python bindings hold the GIL while they block on the network, so a protocol emulator
must never share a process with the client it serves. `serve_in_child` is the child's loop: it
builds the server, reports ``("ready", info)``, then answers ``(name, args)`` requests with
``("ok", value)`` / ``("error", repr)``; ``("after", (delay_s, name, args))`` schedules a call in
the child (so a fault can fire while the parent is blocked inside a client call). `ChildServer`
is the parent side; every wait has a timeout, so a wedged child raises instead of hanging.
"""

from __future__ import annotations

import logging
import multiprocessing
import threading
from collections.abc import Callable, Iterable
from typing import Any, Protocol


class Served(Protocol):
    def close(self) -> None: ...


def serve_in_child(conn: Any, build: Callable[[], Served], info: Callable[[Any], Any]) -> None:
    """The child's main loop (``build`` starts the server; ``info(server)`` answers "info")."""
    logging.basicConfig(level=logging.WARNING)
    try:
        server = build()
    except Exception as exc:
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    conn.send(("ready", info(server)))
    while True:
        try:
            name, args = conn.recv()
        except EOFError:
            break
        if name == "close":
            break
        try:
            if name == "after":
                delay, name, args = args
                threading.Timer(delay, getattr(server, name), args).start()
                conn.send(("ok", None))
            else:
                conn.send(("ok", info(server) if name == "info" else getattr(server, name)(*args)))
        except Exception as exc:
            conn.send(("error", repr(exc)))
    server.close()
    conn.send(("closed", None))


class ChildServer:
    """Parent side of `serve_in_child`. ``target(conn, *args)`` is the child's entry point (a
    module-level function); ``calls`` the names `call` accepts; ``label`` names it in errors."""

    def __init__(self, target: Callable[..., None], args: tuple[Any, ...], calls: Iterable[str], label: str,
                 timeout_s: float, start_error: type[Exception] = RuntimeError) -> None:
        self.timeout_s, self.label, self._calls = timeout_s, label, frozenset(calls)
        self._start_error = start_error
        ctx = multiprocessing.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=target, args=(child, *args), daemon=True)
        self.ready_info: Any = None

    def start(self) -> Any:
        self._proc.start()
        status, value = self._receive()
        if status != "ready":
            self._proc.join(timeout=2.0)
            raise self._start_error(f"{self.label} did not start: {value}")
        self.ready_info = value
        return self

    def _receive(self) -> tuple[str, Any]:
        try:
            if not self._conn.poll(self.timeout_s):
                raise TimeoutError(f"{self.label} process silent for {self.timeout_s} s")
            reply: tuple[str, Any] = self._conn.recv()
        except (EOFError, OSError) as exc:
            raise RuntimeError(f"{self.label} process died (exit code {self._proc.exitcode})") from exc
        return reply

    def call(self, name: str, *args: Any, delay_s: float = 0.0) -> Any:
        """Run ``name(*args)`` in the child now, or ``delay_s`` later (timed in the child)."""
        if name not in self._calls:
            raise ValueError(f"unknown {self.label} call {name!r}; allowed: {', '.join(sorted(self._calls))}")
        self._conn.send(("after", (delay_s, name, args)) if delay_s > 0 else (name, args))
        status, value = self._receive()
        if status != "ok":
            raise RuntimeError(f"{self.label} call {name} failed: {value}")
        return value

    def info(self) -> dict[str, Any]:
        result: dict[str, Any] = self.call("info")
        return result

    def close(self) -> None:
        if self._proc.is_alive():
            try:
                self._conn.send(("close", ()))
                self._receive()
            except (OSError, TimeoutError, RuntimeError, EOFError):
                pass
            self._proc.join(timeout=5.0)
            if self._proc.is_alive():
                self._proc.terminate()
                self._proc.join(timeout=2.0)

    def __enter__(self) -> Any:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

"""Connecting to Ray: an existing cluster by address, or an embedded local instance.

* ``address`` given (``HOST:PORT`` of a head started with ``ray start --head``): its TCP port is
  tried first with a bounded timeout, so an unreachable address fails in ``connect_timeout_s``
  with one line naming it (``ray.init`` itself can wait for minutes); then ``ray.init(address)``.
* no address: an embedded instance with ``num_cpus`` CPUs, no dashboard, on loopback only
  (``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` makes Ray's node-IP detection return 127.0.0.1; see
  ../shared/FACTS.md), shut down again by `RayConnection.close`.

Ray is an optional dependency (``pip install 'clutternav-twin[ray]'``); without it every entry
point says how to install it.
"""

from __future__ import annotations

import os
import socket
from dataclasses import dataclass
from typing import Any

from twin.errors import UsageError

INSTALL_HINT = "Ray is not installed: pip install 'clutternav-twin[ray]' (or pip install ray)"


def import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise UsageError(INSTALL_HINT) from None
    return ray


def parse_address(address: str) -> tuple[str, int]:
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise UsageError(f"--address must be HOST:PORT of a Ray head (e.g. 10.0.0.5:6379), got {address!r}")
    return host, int(port)


# HTTP/2's client connection preface and an empty SETTINGS frame (RFC 9113 §3.4, §6.5): a Ray head's
# GCS port is a gRPC server, which answers with a SETTINGS frame of its own.
H2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])
H2_SETTINGS = 0x4  # frame type


def check_reachable(address: str, timeout_s: float) -> None:
    """The head at ``address`` accepts a TCP connection and answers as a gRPC server (the
    HTTP/2 handshake: its first frame is SETTINGS on stream 0), each step within ``timeout_s``:
    a port that accepts and stays silent, or answers something else, fails here (`UsageError`)
    instead of leaving ``ray.init`` waiting for minutes."""
    host, port = parse_address(address)
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as sock:
            sock.settimeout(timeout_s)
            sock.sendall(H2_PREFACE)
            head = b""
            while len(head) < 9:
                chunk = sock.recv(9 - len(head))
                if not chunk:
                    break
                head += chunk
    except TimeoutError:
        raise UsageError(f"Ray cluster at {address}: the port accepted but sent nothing within {timeout_s:g} s "
                         "(not a Ray head's GCS port?)") from None
    except OSError as exc:
        raise UsageError(f"Ray cluster at {address} unreachable within {timeout_s:g} s: {exc}") from None
    stream = int.from_bytes(head[5:9], "big") & 0x7FFFFFFF if len(head) == 9 else -1
    if len(head) < 9 or head[3] != H2_SETTINGS or stream != 0:
        raise UsageError(f"Ray cluster at {address}: the port does not answer as a Ray head (gRPC); got "
                         f"{head[:9]!r} (give HOST:PORT of `ray start --head`, default port 6379)")


@dataclass
class RayConnection:
    """An open Ray session (``ray.init`` done); `close` ends what this process started."""

    ray: Any
    embedded: bool
    address: str | None

    def close(self) -> None:
        if self.ray.is_initialized():
            self.ray.shutdown()

    def __enter__(self) -> RayConnection:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def connect(address: str | None, num_cpus: int, connect_timeout_s: float = 10.0) -> RayConnection:
    """Join the cluster at ``address`` or start an embedded instance (see the module)."""
    if address:
        parse_address(address)
        check_reachable(address, connect_timeout_s)
    else:
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # loopback only
        # Ray starts its workers at niceness 15; on one busy machine the embedded instance's trials
        # would then crawl behind any other work, where the local backend's processes do not
        os.environ.setdefault("RAY_worker_niceness", "0")
    ray = import_ray()
    kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
    handlers = _python_handlers()
    try:
        if address:
            ray.init(address=address, **kwargs)
        else:  # "local": a new instance even when another one runs on this machine (ray.init() would join it)
            ray.init(address="local", num_cpus=num_cpus, **kwargs)
    finally:
        _restore(handlers)
    return RayConnection(ray, embedded=not address, address=address)


_SIGNALS = ("SIGINT", "SIGTERM")


def _python_handlers() -> dict[int, Any]:
    """This process's SIGINT / SIGTERM handlers (in the main thread; {} elsewhere)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}
    return {int(getattr(signal, n)): signal.getsignal(getattr(signal, n)) for n in _SIGNALS}


def _restore(handlers: dict[int, Any]) -> None:
    """Put ``handlers`` back: ``ray.init`` installs its core worker's native handler for SIGTERM,
    which prints a native stack dump and aborts (exit -6) instead of the CLI's clean interrupt
    (temporary files removed, one line, exit 130)."""
    import signal

    for signum, handler in handlers.items():
        if handler is not None:
            signal.signal(signum, handler)

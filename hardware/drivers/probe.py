"""Bounded checks of a UR controller before ur_rtde takes over: every network step has a deadline.

ur_rtde bounds only the TCP connect; a controller that accepts the connection but never
answers leaves its constructors blocked in the RTDE handshake for good. Before handing over,
`probe_controller` speaks the first step of each protocol itself, on a raw socket with a
timeout: the dashboard server's greeting line (port 29999) and the RTDE protocol-version
request (port 30004; RTDE guide: ``uint16 size, uint8 type 'V', uint16 version`` →
``uint8 accepted``). `bounded` runs a blocking call (the ur_rtde constructors) in a thread and
gives up after a deadline.
"""

from __future__ import annotations

import socket
import struct
import threading
import time
from collections.abc import Callable
from typing import TypeVar

from twin.errors import LinkError

T = TypeVar("T")
RTDE_VERSION = 2  # the protocol version ur_rtde 1.6 asks for


class ProtocolRefused(LinkError):
    """The peer answered, but refused (e.g. the RTDE protocol version)."""


def _recv_exact(sock: socket.socket, n: int, deadline: float, what: str) -> bytes:
    buf = b""
    while len(buf) < n:
        left = deadline - time.monotonic()
        if left <= 0:
            raise LinkError(f"{what}: no answer within the timeout")
        sock.settimeout(left)
        try:
            chunk = sock.recv(n - len(buf))
        except TimeoutError:
            raise LinkError(f"{what}: no answer within the timeout") from None
        if not chunk:
            raise LinkError(f"{what}: the peer closed the connection")
        buf += chunk
    return buf


def _connect(host: str, port: int, timeout_s: float, what: str) -> socket.socket:
    try:
        return socket.create_connection((host, port), timeout=timeout_s)
    except OSError as exc:
        raise LinkError(f"{what} unreachable: {exc}") from exc


def probe_rtde(host: str, port: int, timeout_s: float) -> None:
    """The RTDE server answers a protocol-version request within ``timeout_s`` (all steps)."""
    what = f"UR controller {host}:{port} (RTDE)"
    deadline = time.monotonic() + timeout_s
    with _connect(host, port, timeout_s, what) as sock:
        sock.sendall(struct.pack(">HBH", 5, ord("V"), RTDE_VERSION))
        size, ptype = struct.unpack(">HB", _recv_exact(sock, 3, deadline, what))
        if ptype != ord("V") or size < 4:
            raise LinkError(f"{what}: not an RTDE server (answered package type {ptype}, size {size})")
        (accepted,) = struct.unpack(">B", _recv_exact(sock, size - 3, deadline, what)[:1])
    if not accepted:
        raise ProtocolRefused(f"RTDE protocol version {RTDE_VERSION} refused by {host}:{port}")


def probe_dashboard(host: str, port: int, timeout_s: float) -> None:
    """The dashboard server sends its greeting line within ``timeout_s``."""
    what = f"UR controller {host}:{port} (dashboard)"
    deadline = time.monotonic() + timeout_s
    with _connect(host, port, timeout_s, what) as sock:
        line = b""
        while not line.endswith(b"\n") and len(line) < 4096:
            line += _recv_exact(sock, 1, deadline, what)
    if b"dashboard" not in line.lower():
        raise LinkError(f"{what}: unexpected greeting {line[:60]!r}")


def bounded(fn: Callable[[], T], timeout_s: float, what: str) -> T:
    """``fn()`` in a daemon thread; `ConnectionError` when it has not returned in ``timeout_s``
    (the thread is abandoned: a blocked C++ constructor cannot be cancelled)."""
    box: dict[str, object] = {}

    def target() -> None:
        try:
            box["value"] = fn()
        except BaseException as exc:
            box["error"] = exc

    t = threading.Thread(target=target, name=f"bounded {what}", daemon=True)
    t.start()
    t.join(timeout_s)
    if t.is_alive():
        raise LinkError(f"{what}: no answer within {timeout_s:g} s")
    if "error" in box:
        raise box["error"]  # type: ignore[misc]
    return box["value"]  # type: ignore[return-value]

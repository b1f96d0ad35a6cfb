"""Bounded checks of a UR controller before ur_rtde takes over: every network step has a deadline.

ur_rtde bounds only the TCP connect; a controller that accepts the connection but never
answers leaves its constructors blocked in the RTDE handshake for good. Before handing over,
the driver speaks the handshakes itself first, on a raw socket, every read with the timeout: the
dashboard server's greeting line (port 29999) and every stage of the RTDE handshake ur_rtde
makes (port 30004; RTDE guide, packages ``uint16 size, uint8 type, payload``: protocol version
``V`` → ``uint8 accepted``, controller version ``v``, output set-up ``O``, start ``S``, the
first data package ``U``, pause ``P``). `bounded` runs a blocking call (the ur_rtde constructors) in a thread and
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
MAX_RTDE_PACKAGE = 4096  # bytes: an RTDE package's size field beyond this is not RTDE (the guide's are smaller)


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


def _package(sock: socket.socket, ptype: str, payload: bytes, what: str, stage: str, timeout_s: float
             ) -> bytes:
    """Send one RTDE package and read the peer's answer of the same type (data packages that
    arrive first are skipped), all within ``timeout_s``; the answer's payload."""
    deadline = time.monotonic() + timeout_s
    sock.sendall(struct.pack(">HB", 3 + len(payload), ord(ptype)) + payload)
    return _answer(sock, ptype, what, stage, timeout_s, deadline)


def _answer(sock: socket.socket, ptype: str, what: str, stage: str, timeout_s: float, deadline: float) -> bytes:
    """The payload of the next package of type ``ptype`` (data packages streamed before it are
    skipped) before ``deadline``; `LinkError` naming the ``stage`` otherwise."""
    while True:
        try:
            size, got = struct.unpack(">HB", _recv_exact(sock, 3, deadline, what))
            if not 3 <= size <= MAX_RTDE_PACKAGE:
                raise LinkError(f"{what}: not an RTDE server (a package of {size} bytes)")
            body = _recv_exact(sock, size - 3, deadline, what)
        except LinkError as exc:
            if "within the timeout" not in str(exc):
                raise
            raise LinkError(f"{what}: no answer to the {stage} within {timeout_s:g} s") from None
        if got == ord(ptype):
            return body
        if got != ord("U") or ptype == "V":
            raise LinkError(f"{what}: not an RTDE server (answered the {stage} with package type {got}, "
                            f"size {size})")


def probe_rtde(host: str, port: int, timeout_s: float) -> None:
    """The RTDE server answers every step of the handshake ur_rtde makes, each within
    ``timeout_s``: the protocol-version request, the controller-version request, an output
    set-up (``timestamp`` at 125 Hz), the start request, the first data package, and the pause
    (RTDE guide; a controller that answers the version and then hangs blocked ur_rtde for good)."""
    what = f"UR controller {host}:{port} (RTDE)"
    with _connect(host, port, timeout_s, what) as sock:
        accepted = _package(sock, "V", struct.pack(">H", RTDE_VERSION), what, "protocol-version request", timeout_s)
        if not accepted[:1].strip(b"\0"):
            raise ProtocolRefused(f"RTDE protocol version {RTDE_VERSION} refused by {host}:{port}")
        _package(sock, "v", b"", what, "controller-version request", timeout_s)
        rid = _package(sock, "O", struct.pack(">d", 125.0) + b"timestamp", what, "output set-up", timeout_s)[:1]
        if rid in (b"", b"\0"):
            raise LinkError(f"{what}: output set-up refused (recipe 'timestamp' at 125 Hz)")
        _package(sock, "S", b"", what, "start request", timeout_s)
        _answer(sock, "U", what, "first data package (after the start)", timeout_s, time.monotonic() + timeout_s)
        _package(sock, "P", b"", what, "pause request", timeout_s)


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

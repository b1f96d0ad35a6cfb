"""Free loopback addresses for emulators that must serve fixed ports.

ur_rtde 1.6 connects to fixed ports (RTDE 30004, dashboard 29999, script 30003), so two UR
emulators on one machine need two addresses. Every address of 127.0.0.0/8 is the loopback
interface on Linux, so `free_loopback_host` draws one of its ~16 million at random and probes
it by binding each of the given ports (and releasing them): an address some other emulator
serves on fails the probe and another is drawn. Two processes drawing at the same moment collide
with probability ~1e-7 per draw, and a collision shows as "address in use" when the emulator
binds, never as a silent share. The draw is deliberately unseeded (a numpy ``Generator`` from
fresh OS entropy): two test runs started together must not draw the same addresses.

Why not network namespaces: they need root (or user namespaces, often disabled) and the client
would have to run inside the namespace too; random loopback addresses need neither.
"""

from __future__ import annotations

import socket
from collections.abc import Iterable

import numpy as np

UR_PORTS = (30004, 29999, 30003)  # fixed in ur_rtde


def _bindable(host: str, ports: Iterable[int]) -> bool:
    held: list[socket.socket] = []
    try:
        for port in ports:
            s = socket.socket()
            held.append(s)
            s.bind((host, port))
        return True
    except OSError:
        return False
    finally:
        for s in held:
            s.close()


def free_loopback_host(ports: Iterable[int] = UR_PORTS, tries: int = 64) -> str:
    """A random 127.a.b.c (a ≥ 1, so never 127.0.x.y) on which every port of ``ports`` binds now.

    :param ports: the TCP ports the caller will serve on that address.
    :param tries: draws before giving up (`OSError`).
    """
    rng = np.random.default_rng()
    wanted = tuple(ports)
    for _ in range(tries):
        a, b, c = (int(v) for v in rng.integers((1, 0, 1), (255, 256, 255)))
        host = f"127.{a}.{b}.{c}"
        if _bindable(host, wanted):
            return host
    raise OSError(f"no loopback address with ports {wanted} free after {tries} draws")


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that is free on ``host`` now (bind to port 0, read it back, release it).

    :param host: the address the port is for.
    """
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])

"""Loopback addresses and ports for the tests that serve real protocols (RTDE, dashboard, script
port, Modbus, the twin's state) on this machine.

ur_rtde connects to fixed ports (29999, 30003, 30004), so every emulator needs an address of its
own. `fresh_host` draws a random 127.a.b.c on which those ports bind right now
(`hardware.emulate.loopback.free_loopback_host`: probed by binding, no fixed 127.0.x.y), so two
test sessions — or two pytest-xdist workers — can serve emulators at the same time. Other ports
come from `free_port` on that host (the kernel hands one out). `silent_host` is an address
nothing listens on (an unreachable robot).
"""

from __future__ import annotations

from hardware.emulate.loopback import UR_PORTS, free_loopback_host, free_port

__all__ = ["UR_PORTS", "free_port", "fresh_host", "silent_host"]


def fresh_host() -> str:
    """A random loopback address whose UR ports are free now (one per emulator)."""
    return free_loopback_host()


def silent_host() -> str:
    """A random loopback address with nothing listening on the UR ports (connections refused)."""
    return free_loopback_host()

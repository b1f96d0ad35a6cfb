"""Loopback addresses and ports for the tests that serve real protocols (RTDE, dashboard, script
port, Modbus, the twin's state) on this machine.

Each such test module serves on its own ``127.0.x.y`` host (so two modules never share a port
space), and takes its ports from `free_port`: a port the kernel just handed out on 127.0.0.1.
Emulator ports that the UR protocol fixes (29999, 30003, 30004) are served on the module's
host; that is why two test sessions must not run at the same time on one machine.
"""

from __future__ import annotations

import socket


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that is free on ``host`` now (bind to port 0, read it back, release it)."""
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])

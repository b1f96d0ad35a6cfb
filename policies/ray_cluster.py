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


def check_reachable(address: str, timeout_s: float) -> None:
    host, port = parse_address(address)
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as exc:
        raise UsageError(f"Ray cluster at {address} unreachable within {timeout_s:g} s: {exc}") from None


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
    if address:
        ray.init(address=address, **kwargs)
    else:
        ray.init(num_cpus=num_cpus, **kwargs)
    return RayConnection(ray, embedded=not address, address=address)

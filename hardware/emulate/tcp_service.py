"""The accept loop the emulator's plain-TCP servers share (dashboard, script port, twin state).

`TcpService` listens on ``(host, port)`` (port 0: any free port, read back after `start`), serves
each client on its own daemon thread through `handle`, and on `close` drops every client and
joins the accept thread (bounded: 2 s). ``refuse_until`` (a ``time.perf_counter`` time) closes
connections at once until then — how the emulator plays a controller that is rebooting.
"""

from __future__ import annotations

import socket
import threading
import time


class TcpService:
    """Accepts clients on ``(host, port)``, one thread each; `handle` serves one client."""

    name = "tcp"

    def __init__(self, host: str, port: int) -> None:
        self.host, self.port = host, port
        self.refuse_until = 0.0  # perf_counter time; connections before it are closed at once
        self._listener: socket.socket | None = None
        self._clients: list[socket.socket] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self._listener = socket.create_server((self.host, self.port))
        self._listener.settimeout(0.1)
        self.port = self._listener.getsockname()[1]
        self._thread = threading.Thread(target=self._accept_loop, name=self.name, daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self.drop_clients()
        if self._listener is not None:
            self._listener.close()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def drop_clients(self) -> None:
        with self._lock:
            clients, self._clients = self._clients, []
        for c in clients:
            try:
                c.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            c.close()

    def _accept_loop(self) -> None:
        assert self._listener is not None
        while not self._stop.is_set():
            try:
                conn, _ = self._listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            if time.perf_counter() < self.refuse_until:
                conn.close()
                continue
            with self._lock:
                self._clients.append(conn)
            threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _serve(self, conn: socket.socket) -> None:
        try:
            self.handle(conn)
        except OSError:
            pass
        finally:
            with self._lock:
                if conn in self._clients:
                    self._clients.remove(conn)
            conn.close()

    def handle(self, conn: socket.socket) -> None:
        raise NotImplementedError

"""Emulator of the UR dashboard server (TCP port 29999), and the accept loop the emulator's
plain-TCP servers share.

The dashboard is a line protocol: the server greets with
``Connected: Universal Robots Dashboard Server``; each request is one line ending in ``\\n``
and gets exactly one reply line. Replies follow the wording of UR's dashboard server manual
(e-Series, PolyScope 5) because clients such as ur_rtde's ``DashboardClient`` parse them
(``Robotmode: RUNNING``, ``Program running: true``, ``Safetystatus: PROTECTIVE_STOP``).
"""

from __future__ import annotations

import logging
import socket
import threading
import time
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from hardware.emulate.ur_controller import URControllerEmulator

log = logging.getLogger(__name__)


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


class DashboardServer(TcpService):
    """The dashboard server of `URControllerEmulator` ``controller``."""

    name = "ur-dashboard"
    GREETING = "Connected: Universal Robots Dashboard Server"

    def __init__(self, controller: URControllerEmulator, host: str, port: int = 29999) -> None:
        super().__init__(host, port)
        self.controller = controller
        self.requests: list[str] = []  # every request line, for tests and logs

    def handle(self, conn: socket.socket) -> None:
        conn.sendall((self.GREETING + "\n").encode())
        stream = conn.makefile("rb")
        for raw in stream:
            line = raw.decode("utf-8", "replace").strip()
            if not line:
                continue
            self.requests.append(line)
            reply = self.reply(line)
            conn.sendall((reply + "\n").encode())
            if line == "quit":
                return

    def reply(self, line: str) -> str:
        """The reply line to one request line."""
        from hardware.emulate.ur_controller import RobotMode

        c = self.controller
        cmd = line.lower()
        major, minor, bugfix, build = c.controller_version
        version = f"{major}.{minor}.{bugfix}.{build}"
        simple: dict[str, Any] = {
            "polyscopeversion": f"URSoftware {version} (Mar 22 2021)",
            "version": f"Version: {version}",
            "get serial number": c.config.serial_number,
            "get robot model": c.config.model,
            "is in remote control": "true",
            "robotmode": f"Robotmode: {c.robot_mode.name}",
            "safetymode": f"Safetymode: {c.safety_mode.name}",
            "safetystatus": f"Safetystatus: {c.safety_mode.name}",
            "running": f"Program running: {str(c.program_running).lower()}",
            "programstate": f"{_program_state(c.runtime_state)} rtde_control",
            "isprogramsaved": "true rtde_control",
            "get loaded program": "No program loaded",
            "get operational mode": "NONE",
            "close popup": "closing popup",
            "close safety popup": "closing safety popup",
            "clear operational mode": "operational mode can no longer be controlled",
            "restart safety": "Restarting safety",
        }
        if cmd in simple:
            return str(simple[cmd])
        if cmd == "power on":
            if c.robot_mode <= RobotMode.POWER_OFF:
                c.set_robot_mode(RobotMode.IDLE)
            return "Powering on"
        if cmd == "power off":
            c.set_robot_mode(RobotMode.POWER_OFF)
            return "Powering off"
        if cmd == "brake release":
            if c.robot_mode in (RobotMode.IDLE, RobotMode.POWER_ON):
                c.set_robot_mode(RobotMode.RUNNING)
            return "Brake releasing"
        if cmd == "unlock protective stop":
            if c.unlock_protective_stop():
                return "Protective stop releasing"
            return ("Cannot unlock protective stop until 5s after occurrence. "
                    "Always inspect cause of protective stop before unlocking")
        if cmd == "stop":
            if c.program is None:
                return "Failed to execute: stop"
            c.stop_program()
            return "Stopped"
        if cmd == "play":
            return "Starting program" if c.play() else "Failed to execute: play"
        if cmd == "pause":
            return "Pausing program" if c.pause() else "Failed to execute: pause"
        if cmd == "quit":
            return "Disconnected"
        if cmd == "shutdown":
            c.set_robot_mode(RobotMode.POWER_OFF)
            return "Shutting down"
        if cmd.startswith("load "):
            return f"File not found: {line[5:]}"
        if cmd.startswith("popup "):
            return "showing popup"
        if cmd.startswith("addtolog "):
            c.messages.append(line[9:])
            return "Added log message"
        if cmd.startswith("setuserrole "):
            return "Setting user role: " + line[12:]
        return f"could not understand: '{line}'"


def _program_state(state: Any) -> str:
    from hardware.emulate.ur_controller import RuntimeState

    if state == RuntimeState.PLAYING:
        return "PLAYING"
    if state in (RuntimeState.PAUSED, RuntimeState.PAUSING):
        return "PAUSED"
    return "STOPPED"

"""Emulator of the UR dashboard server (TCP port 29999).

The dashboard is a line protocol: the server greets with
``Connected: Universal Robots Dashboard Server``; each request is one line ending in ``\\n``
and gets exactly one reply line. Replies follow the wording of UR's dashboard server manual
(e-Series, PolyScope 5) because clients such as ur_rtde's ``DashboardClient`` parse them
(``Robotmode: RUNNING``, ``Program running: true``, ``Safetystatus: PROTECTIVE_STOP``).
"""

from __future__ import annotations

import logging
import socket
from typing import Any, Protocol

from hardware.emulate.modes import RobotMode, RuntimeState, SafetyMode
from hardware.emulate.tcp_service import TcpService

log = logging.getLogger(__name__)


class DashboardHost(Protocol):
    """What the dashboard may read and ask of its controller (`URControllerEmulator` is one)."""

    config: Any  # serial_number, model
    controller_version: tuple[int, int, int, int]
    robot_mode: RobotMode
    safety_mode: SafetyMode
    runtime_state: RuntimeState
    program: Any
    messages: list[str]

    @property
    def program_running(self) -> bool: ...
    def set_robot_mode(self, mode: RobotMode) -> None: ...
    def unlock_protective_stop(self) -> bool: ...
    def stop_program(self) -> None: ...
    def play(self) -> bool: ...
    def pause(self) -> bool: ...


class DashboardServer(TcpService):
    """The dashboard server of `URControllerEmulator` ``controller``."""

    name = "ur-dashboard"
    GREETING = "Connected: Universal Robots Dashboard Server"

    def __init__(self, controller: DashboardHost, host: str, port: int = 29999) -> None:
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

    if state == RuntimeState.PLAYING:
        return "PLAYING"
    if state in (RuntimeState.PAUSED, RuntimeState.PAUSING):
        return "PAUSED"
    return "STOPPED"

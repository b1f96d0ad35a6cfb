"""Emulator of a UR controller's RTDE server (TCP port 30004), protocol versions 1 and 2.

Wire format (Universal Robots' RTDE guide), big-endian: every package is ``uint16 size``
(header included) + ``uint8 type`` + payload. Types handled:

    V 86  request protocol version: uint16 version -> uint8 accepted
    v 118 controller version        -> 4 x uint32 (major, minor, bugfix, build)
    O 79  setup outputs: [double frequency (v2)] + "name,name,..." -> uint8 recipe id + types
    I 73  setup inputs: "name,..." -> uint8 recipe id + types (``IN_USE`` if another client
          owns a register, ``NOT_FOUND`` if a name is unknown)
    S 83 / P 80  start / pause streaming -> uint8 accepted
    U 85  data package: uint8 recipe id + packed values (client -> server: input recipe;
          server -> client: output recipe, streamed at the recipe's frequency)

Values come from and go to a `RegisterBus` (the controller emulator): ``read(names)`` returns
the current value of every output variable, ``write(values)`` stores input registers.
Variable names and types are UR's (RTDE guide, "field names and associated types"), tabled
at the end of this module.
"""

from __future__ import annotations

import logging
import socket
import struct
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from hardware.emulate.tcp_service import TcpService

log = logging.getLogger(__name__)

HEADER = struct.Struct(">HB")
MAX_FREQUENCY_HZ = 500.0  # e-Series controller


class RegisterBus(Protocol):
    """What the RTDE server needs from the controller."""

    controller_version: tuple[int, int, int, int]

    def read(self, names: Sequence[str]) -> list[Any]: ...

    def write(self, values: dict[str, Any]) -> None: ...


@dataclass
class _Recipe:
    rid: int
    names: list[str]
    types: list[str]
    fmt: struct.Struct
    frequency: float = 0.0


def _recipe(rid: int, names: list[str], types: list[str]) -> _Recipe:
    fmt = struct.Struct(">B" + "".join(TYPE_FORMATS[t] for t in types))
    return _Recipe(rid, names, types, fmt)


def _flatten(values: Sequence[Any]) -> list[Any]:
    flat: list[Any] = []
    for v in values:
        if isinstance(v, list | tuple):
            flat.extend(v)
        else:
            flat.append(v)
    return flat


@dataclass
class _Session:
    """One client connection: its recipes and the streaming thread."""

    sock: socket.socket
    peer: str
    version: int = 1
    outputs: list[_Recipe] = field(default_factory=list)
    inputs: dict[int, _Recipe] = field(default_factory=dict)
    streaming: threading.Event = field(default_factory=threading.Event)
    closed: threading.Event = field(default_factory=threading.Event)
    send_lock: threading.Lock = field(default_factory=threading.Lock)
    stalled: bool = False  # `RTDEServer.stall_after` reached: nothing more is answered
    sent_packages: int = 0

    def send(self, ptype: int, payload: bytes) -> None:
        with self.send_lock:
            self.sock.sendall(HEADER.pack(HEADER.size + len(payload), ptype) + payload)


class RTDEServer(TcpService):
    """Serves the RTDE protocol on ``(host, port)`` for any number of clients, each in its own
    thread; input registers claimed by one connection are ``IN_USE`` for the others. The accept
    loop, connection refusal and dropping are `TcpService`'s."""

    name = "rtde-accept"

    def __init__(self, bus: RegisterBus, host: str = "127.0.0.1", port: int = 30004) -> None:
        super().__init__(host, port)
        self.bus = bus
        self._sessions: list[_Session] = []
        self._owners: dict[str, _Session] = {}
        self._threads: list[threading.Thread] = []  # streaming threads
        self.accepted_versions: tuple[int, ...] = (1, 2)  # RTDE protocol versions answered "accepted"
        self.stall_after = ""  # fault injection: after answering this package type, a session answers nothing

    # lifecycle --------------------------------------------------------------------------
    def close(self) -> None:
        super().close()
        for t in self._threads:
            t.join(timeout=2.0)

    def drop_clients(self) -> None:
        """Close every client connection (fault injection: a pulled cable)."""
        with self._lock:
            sessions = list(self._sessions)
        for s in sessions:
            s.closed.set()
        super().drop_clients()

    @property
    def sessions(self) -> list[_Session]:
        with self._lock:
            return list(self._sessions)

    def _spawn(self, target: Any, name: str, *args: Any) -> None:
        t = threading.Thread(target=target, args=args, name=name, daemon=True)
        t.start()
        self._threads = [x for x in self._threads if x.is_alive()] + [t]

    def handle(self, conn: socket.socket) -> None:
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        host, port = conn.getpeername()[:2]
        session = _Session(conn, f"{host}:{port}")
        with self._lock:
            self._sessions.append(session)
        self._serve_session(session)

    # one connection ---------------------------------------------------------------------
    def _serve_session(self, s: _Session) -> None:
        try:
            while not self._stop.is_set() and not s.closed.is_set():
                header = _recv_exact(s.sock, HEADER.size)
                size, ptype = HEADER.unpack(header)
                payload = _recv_exact(s.sock, size - HEADER.size)
                if s.stalled:
                    continue  # a hung controller: reads, never answers, never streams
                s.stalled = bool(self.stall_after) and ptype == ord(self.stall_after[0])
                self._handle(s, ptype, payload)  # its answer still goes out
        except (ConnectionError, OSError):
            pass
        finally:
            s.closed.set()
            s.streaming.clear()
            s.sock.close()
            with self._lock:
                if s in self._sessions:
                    self._sessions.remove(s)
                for name in [n for n, o in self._owners.items() if o is s]:
                    del self._owners[name]

    def _handle(self, s: _Session, ptype: int, payload: bytes) -> None:
        log.debug("RTDE %s <- %s %r", s.peer, chr(ptype), payload[:200])
        if ptype == ord("V"):
            (version,) = struct.unpack(">H", payload[:2])
            ok = version in self.accepted_versions
            if ok:
                s.version = version
            s.send(ptype, struct.pack(">B", int(ok)))
        elif ptype == ord("v"):
            s.send(ptype, struct.pack(">IIII", *self.bus.controller_version))
        elif ptype == ord("O"):
            self._setup_outputs(s, payload)
        elif ptype == ord("I"):
            self._setup_inputs(s, payload)
        elif ptype == ord("S"):
            ok = bool(s.outputs) or bool(s.inputs)
            s.send(ptype, struct.pack(">B", int(ok)))  # the reply goes before any data
            if ok and not s.streaming.is_set() and not s.stalled:
                s.streaming.set()
                self._spawn(self._stream, "rtde-stream", s)
        elif ptype == ord("P"):
            s.streaming.clear()
            s.send(ptype, struct.pack(">B", 1))
        elif ptype == ord("U"):
            self._data_in(s, payload)
        else:
            log.warning("RTDE %s: unknown package type %d ignored", s.peer, ptype)

    def _setup_outputs(self, s: _Session, payload: bytes) -> None:
        frequency = 125.0
        if s.version >= 2:
            (frequency,) = struct.unpack(">d", payload[:8])
            payload = payload[8:]
        names = [n for n in payload.decode("ascii").split(",") if n]
        types = [output_type(n) for n in names]
        bad = not (0.0 < frequency <= MAX_FREQUENCY_HZ)
        if "NOT_FOUND" in types or bad:
            log.warning("RTDE %s: output setup refused (f=%s, %s)", s.peer, frequency, names)
            rid = 0
        else:
            rid = len(s.outputs) + 1
            recipe = _recipe(rid, names, types)
            recipe.frequency = frequency
            s.outputs.append(recipe)
        s.send(ord("O"), struct.pack(">B", rid) + ",".join(types).encode("ascii"))

    def _setup_inputs(self, s: _Session, payload: bytes) -> None:
        names = [n for n in payload.decode("ascii").split(",") if n]
        types = [INPUT_TYPES.get(n, "NOT_FOUND") for n in names]
        with self._lock:
            for i, n in enumerate(names):
                owner = self._owners.get(n)
                if types[i] != "NOT_FOUND" and owner is not None and owner is not s:
                    types[i] = "IN_USE"
            ok = all(t not in ("NOT_FOUND", "IN_USE") for t in types)
            if ok:
                for n in names:
                    self._owners[n] = s
        rid = 0
        if ok:
            rid = len(s.inputs) + 1
            s.inputs[rid] = _recipe(rid, names, types)
        else:
            log.warning("RTDE %s: input setup refused: %s", s.peer, dict(zip(names, types, strict=True)))
        s.send(ord("I"), struct.pack(">B", rid) + ",".join(types).encode("ascii"))

    def _data_in(self, s: _Session, payload: bytes) -> None:
        recipe = s.inputs.get(payload[0]) if payload else None
        if recipe is None or len(payload) != recipe.fmt.size:
            log.warning("RTDE %s: data package for unknown/mis-sized recipe dropped", s.peer)
            return
        flat = list(recipe.fmt.unpack(payload))[1:]
        values: dict[str, Any] = {}
        for name, t in zip(recipe.names, recipe.types, strict=True):
            n = 6 if t.startswith("VECTOR6") else 3 if t == "VECTOR3D" else 1
            values[name] = flat[:n] if n > 1 else flat[0]
            flat = flat[n:]
        self.bus.write(values)

    def _stream(self, s: _Session) -> None:
        """Send every output recipe at its frequency (sleeping to absolute deadlines)."""
        recipes = list(s.outputs)
        if not recipes:
            return
        period = 1.0 / max(r.frequency for r in recipes)
        deadline = time.perf_counter()
        try:
            while s.streaming.is_set() and not s.closed.is_set() and not self._stop.is_set():
                for r in recipes:
                    values = _flatten(self.bus.read(r.names))
                    s.send(ord("U"), r.fmt.pack(r.rid, *values))
                s.sent_packages += 1
                deadline += period
                delay = deadline - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                else:
                    deadline = time.perf_counter()  # fell behind: do not burst
        except (OSError, struct.error) as exc:
            log.debug("RTDE %s: stream ended: %s", s.peer, exc)


def _recv_exact(sock: socket.socket, n: int) -> bytes:
    buf = bytearray()
    while len(buf) < n:
        chunk = sock.recv(n - len(buf))
        if not chunk:
            raise ConnectionError("peer closed the connection")
        buf.extend(chunk)
    return bytes(buf)


# Variable tables (UR RTDE guide). Struct codes of the wire types: ----------------------------
TYPE_FORMATS: dict[str, str] = {
    "BOOL": "?", "UINT8": "B", "UINT32": "I", "UINT64": "Q", "INT32": "i", "DOUBLE": "d",
    "VECTOR3D": "3d", "VECTOR6D": "6d", "VECTOR6INT32": "6i", "VECTOR6UINT32": "6I",
}

_V6 = (
    "target_q target_qd target_qdd target_current target_moment actual_q actual_qd "
    "actual_current actual_current_window joint_control_output actual_TCP_pose actual_TCP_speed "
    "actual_TCP_force target_TCP_pose target_TCP_speed joint_temperatures actual_joint_voltage "
    "ft_raw_wrench payload_inertia actual_current_as_torque target_current_as_torque"
)
_DOUBLE = (
    "timestamp actual_execution_time speed_scaling target_speed_fraction actual_momentum "
    "actual_main_voltage actual_robot_voltage actual_robot_current standard_analog_input0 "
    "standard_analog_input1 standard_analog_output0 standard_analog_output1 io_current "
    "euromap67_24V_voltage euromap67_24V_current tool_analog_input0 tool_analog_input1 "
    "tool_output_current tool_temperature tcp_force_scalar payload "
    "joint_position_deviation_ratio collision_detection_ratio"
)
_UINT32 = (
    "robot_status_bits safety_status_bits runtime_state analog_io_types euromap67_input_bits "
    "euromap67_output_bits tool_mode tool_analog_input_types script_control_line "
    "output_bit_registers0_to_31 output_bit_registers32_to_63 input_bit_registers0_to_31 "
    "input_bit_registers32_to_63"
)
OUTPUT_TYPES: dict[str, str] = {
    **dict.fromkeys(_V6.split(), "VECTOR6D"),
    **dict.fromkeys(_DOUBLE.split(), "DOUBLE"),
    **dict.fromkeys(_UINT32.split(), "UINT32"),
    **dict.fromkeys(
        "robot_mode safety_mode safety_status tool_output_voltage time_scale_source".split(),
        "INT32",
    ),
    **dict.fromkeys("actual_digital_input_bits actual_digital_output_bits".split(), "UINT64"),
    **dict.fromkeys(
        "actual_tool_accelerometer elbow_position elbow_velocity payload_cog".split(), "VECTOR3D"
    ),
    **dict.fromkeys(
        "tool_output_mode tool_digital_output0_mode tool_digital_output1_mode".split(), "UINT8"
    ),
    "joint_mode": "VECTOR6INT32",
}
INPUT_TYPES: dict[str, str] = {
    "speed_slider_mask": "UINT32",
    "speed_slider_fraction": "DOUBLE",
    "input_bit_registers0_to_31": "UINT32",
    "input_bit_registers32_to_63": "UINT32",
    "external_force_torque": "VECTOR6D",
    "standard_analog_output_0": "DOUBLE",
    "standard_analog_output_1": "DOUBLE",
    **dict.fromkeys(
        "standard_digital_output_mask standard_digital_output configurable_digital_output_mask "
        "configurable_digital_output tool_digital_output_mask tool_digital_output "
        "standard_analog_output_mask standard_analog_output_type".split(),
        "UINT8",
    ),
}
for _i in range(48):
    INPUT_TYPES[f"input_int_register_{_i}"] = "INT32"
    INPUT_TYPES[f"input_double_register_{_i}"] = "DOUBLE"
    OUTPUT_TYPES[f"output_int_register_{_i}"] = "INT32"
    OUTPUT_TYPES[f"output_double_register_{_i}"] = "DOUBLE"
for _i in range(64, 128):
    INPUT_TYPES[f"input_bit_register_{_i}"] = "BOOL"
    OUTPUT_TYPES[f"output_bit_register_{_i}"] = "BOOL"


def output_type(name: str) -> str:
    """RTDE type of an output variable: controller outputs, and every input variable (the
    controller also reports inputs back); ``NOT_FOUND`` for anything else."""
    return OUTPUT_TYPES.get(name) or INPUT_TYPES.get(name) or "NOT_FOUND"

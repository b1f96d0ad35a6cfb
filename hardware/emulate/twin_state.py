"""The twin's world state over a small local socket: what `clutternav run --camera twin` sees.

The real cell has a camera; the emulated cell's "world" is the twin's scene, which lives in the
emulator process. `TwinStateServer` serves it on TCP (default port 30100) as JSON lines: each
request is one JSON object on one line, each reply one JSON object on one line; a ``depth``
reply is followed by ``bytes`` raw bytes (float32, little-endian, row-major H × W, metres,
NaN = no return).

    {"op": "info"}             -> scenario, seed, objects, target, removed, lost, binned,
                                  sim_time, realtime_factor
    {"op": "boxes"}            -> boxes: [{name, pos, size, quat}] of the present objects (base
                                  frame, m, quat w-x-y-z), removed, at_rest, sim_time
    {"op": "pos", "name": N}   -> pos (m) of object N, present
    {"op": "depth"}            -> width, height, fx, fy, cx, cy (px), T_base_cam (4×4, OpenCV
                                  optical frame), bytes; then the depth image

Reads happen under the twin's lock, between physics steps. Errors reply ``{"error": text}``.
`TwinStateClient` is the matching client (every call bounded by ``timeout_s`` as a whole — a
service that drips a byte at a time cannot stretch it —, a reply line of at most `MAX_LINE`
bytes, a payload of at most `MAX_PAYLOAD`, an ``info`` answer checked against `INFO_SCHEMA`; a
failure is a `twin.errors.LinkError`). ``boxes`` and ``pos`` are the emulated cell's ground truth: while the
client's ``truth_forbidden`` is set they raise outside a `twin.truth.scoring` block.
"""

from __future__ import annotations

import json
import socket
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from hardware.emulate.tcp_service import TcpService
from twin import truth
from twin.errors import LinkError
from twin.geometry.box import Box
from twin.perception.camera import CameraModel
from twin.schema import Bad, Schema, integer, list_of, number, text

STATE_PORT = 30100
MAX_LINE = 4 << 20  # bytes of one reply line (the boxes of a 1000-object pile are ~0.3 MB)
MAX_PAYLOAD = 64 << 20  # bytes after a reply (a 4K depth frame in float32 is 33 MB)
INFO_SCHEMA = Schema("info answer", {
    "scenario": text(non_empty=True), "seed": integer(0, 2**32 - 1), "objects": list_of(text(non_empty=True), 1, 1000),
    "target": text(), "realtime_factor": number(0.1, 10.0),
}, required=frozenset({"scenario", "seed", "objects", "target", "realtime_factor"}), open=True)


class TwinStateServer(TcpService):
    """Serves ``handler(request) -> (reply, payload bytes | None)`` as JSON lines."""

    name = "twin-state"

    def __init__(self, handler: Callable[[dict[str, Any], dict[str, Any]], tuple[dict[str, Any], bytes | None]],
                 host: str, port: int = STATE_PORT) -> None:
        super().__init__(host, port)
        self.handler = handler

    def handle(self, conn: socket.socket) -> None:
        stream = conn.makefile("rb")
        context: dict[str, Any] = {}  # per-connection resources (a renderer)
        try:
            for raw in stream:
                try:
                    request = json.loads(raw)
                    reply, payload = self.handler(request, context)
                except Exception as exc:  # a bad request must not kill the service
                    reply, payload = {"error": f"{type(exc).__name__}: {exc}"}, None
                conn.sendall((json.dumps(reply) + "\n").encode())
                if payload is not None:
                    conn.sendall(payload)
        finally:
            closer = context.get("close")
            if callable(closer):
                closer()


def box_to_json(b: Box) -> dict[str, Any]:
    return {"name": b.name, "pos": b.pos.tolist(), "size": np.asarray(b.size).tolist(), "quat": b.quat.tolist()}


def box_from_json(d: dict[str, Any]) -> Box:
    return Box(str(d["name"]), np.array(d["pos"], float), np.array(d["size"], float), np.array(d["quat"], float))


class TwinStateClient:
    """Client of `TwinStateServer`. Raises `LinkError` (a `ConnectionError`) when the service is
    unreachable, silent or speaks another protocol."""

    truth_forbidden = False  # `twin.truth`: boxes and pos are the emulated cell's ground truth

    def __init__(self, host: str, port: int = STATE_PORT, timeout_s: float = 5.0) -> None:
        self.host, self.port, self.timeout_s = host, port, timeout_s
        try:
            self._sock = socket.create_connection((host, port), timeout=timeout_s)
        except OSError as exc:
            raise LinkError(f"twin state service {host}:{port} unreachable: {exc}") from exc
        self._sock.settimeout(timeout_s)
        self._buf = b""
        self._io = threading.Lock()

    def _recv(self, deadline: float) -> None:
        """More bytes into the buffer, waiting at most until ``deadline`` (monotonic s)."""
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError
        self._sock.settimeout(left)
        chunk = self._sock.recv(1 << 16)
        if not chunk:
            raise LinkError(f"twin state service {self.host}:{self.port} closed the link")
        self._buf += chunk

    def _line(self, deadline: float) -> bytes:
        while b"\n" not in self._buf:
            if len(self._buf) > MAX_LINE:
                raise LinkError(f"twin state service {self.host}:{self.port}: a reply line longer than "
                                f"{MAX_LINE} bytes (not the twin state protocol)")
            self._recv(deadline)
        line, _, self._buf = self._buf.partition(b"\n")
        return line

    def _exact(self, n: int, deadline: float) -> bytes:
        while len(self._buf) < n:
            self._recv(deadline)
        out, self._buf = self._buf[:n], self._buf[n:]
        return out

    def request(self, op: str, **args: Any) -> tuple[dict[str, Any], bytes | None]:
        with self._io:
            try:
                deadline = time.monotonic() + self.timeout_s  # the whole exchange, not each read
                self._sock.settimeout(self.timeout_s)
                self._sock.sendall((json.dumps({"op": op, **args}) + "\n").encode())
                reply: dict[str, Any] = json.loads(self._line(deadline))
                size = reply.get("bytes") if isinstance(reply, dict) else None
                if size is not None and (isinstance(size, bool) or not isinstance(size, int)
                                         or not 0 <= size <= MAX_PAYLOAD):
                    raise LinkError(f"twin state service {self.host}:{self.port}: a payload of {str(size)[:40]} "
                                    f"bytes announced; at most {MAX_PAYLOAD} allowed")
                payload = self._exact(size, deadline) if size is not None else None
            except TimeoutError:
                raise LinkError(f"twin state service {self.host}:{self.port}: no answer to {op!r} "
                                      f"within {self.timeout_s:g} s") from None
            except OSError as exc:
                raise LinkError(f"twin state service {self.host}:{self.port}: {exc}") from exc
            except (ValueError, TypeError, AttributeError):
                raise LinkError(f"twin state service {self.host}:{self.port}: the answer to {op!r} is "
                                      "not the twin state protocol (JSON line)") from None
        if "error" in reply:
            raise LinkError(f"twin state service refused {op!r}: {reply['error']}")
        return reply, payload

    def info(self) -> dict[str, Any]:
        """The cell's scenario, seed, objects, target, ... (checked against `INFO_SCHEMA`)."""
        try:
            return INFO_SCHEMA.check(self.request("info")[0])
        except Bad as exc:
            raise LinkError(f"twin state service {self.host}:{self.port}: the info answer's {exc}") from None

    def boxes(self) -> tuple[list[Box], set[str], bool]:
        """Present objects' true boxes, the removed names, and whether the pile is at rest."""
        truth.check(self, "TwinStateClient.boxes")
        reply, _ = self.request("boxes")
        return [box_from_json(b) for b in reply["boxes"]], set(reply["removed"]), bool(reply["at_rest"])

    def pos(self, name: str) -> np.ndarray:
        truth.check(self, "TwinStateClient.pos")
        return np.array(self.request("pos", name=name)[0]["pos"], float)

    def depth(self) -> tuple[np.ndarray, CameraModel]:
        """One depth frame (m, NaN invalid) of the twin's overhead camera and its model."""
        r, payload = self.request("depth")
        assert payload is not None
        depth = np.frombuffer(payload, dtype="<f4").reshape(int(r["height"]), int(r["width"])).copy()
        cam = CameraModel(int(r["width"]), int(r["height"]), float(r["fx"]), float(r["fy"]), float(r["cx"]),
                          float(r["cy"]), np.array(r["T_base_cam"], float), "twin")
        return depth, cam

    def close(self) -> None:
        try:
            self._sock.close()
        except OSError:
            pass

    def __enter__(self) -> TwinStateClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

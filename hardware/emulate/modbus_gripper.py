"""`ModbusGripperServer`: a Modbus TCP server that plays the Robotiq 3F, backed by any
`twin.robot.interface.Gripper` (the twin's `SimGripper`, or `KinematicGripperEmulator`).

Register map as the device (../../../shared/FACTS.md): FC16 writes to holding registers 0-7 are
the request image (partial writes such as the 3-register activation update just those
registers); FC04 reads of input registers 0-7 return the status image, refreshed at
``update_hz`` (100 Hz on the real device) from ``backend.status()``. Any unit id is served (the
real gripper does not seem to check it).

Each write is decoded (`decode_request`) and forwarded on its edges, always through the
backend's non-blocking calls and under ``lock`` (shared with whoever steps the physics):
    rACT 1 -> 0: ``backend.reset()`` if it has one (else the status is masked as reset);
    rACT 0 -> 1: ``backend.activate(timeout_s=0.0)``;
    rMOD != gMOD (after activation, or with rGTO = 1): ``backend.set_mode(mode, timeout_s=0.0)``
        as soon as the backend reports gIMC = 3;
    rGTO = 1 with a new finger-A position/speed/force (or a rGTO / rMOD edge):
        ``backend.move(p, v, f, wait=False)`` once gIMC = 3 and gMOD = rMOD; until then gFLT
        reads 0x05 / 0x06 ("action delayed") as on the device;
    rGTO 1 -> 0: ``backend.stop()`` if it has one;
    rGTO = 1 with rACT = 0: nothing moves, gFLT reads 0x07 as on the device.
Per-finger requests (rICF/rICS), rGLV and rATR are decoded but not forwarded (the `Gripper`
protocol has one position for all fingers).

Status bytes follow the manual exactly (`manual_status`): without rGTO the motion and
object-status bits read 0, so a client written from the manual's example sees 0x11 -> 0x31 on
activation and 0x39 -> 0xF9 (or 0xB9) on a go-to.

Fault injection: `inject_fault` (gFLT reported until a reset), `drop_connections` (close the
client sockets), `set_offline` (stop listening: connects are refused), `stall_activation`
(activation requests are swallowed: gACT = 1, gIMC = 1 forever).
"""

from __future__ import annotations

import asyncio
import logging
import threading
from concurrent.futures import Future
from dataclasses import replace
from typing import Any

from pymodbus.server import ModbusTcpServer
from pymodbus.simulator import DataType, SimData, SimDevice

from hardware.drivers.robotiq_registers import (
    REQUEST_REGISTER_COUNT,
    STATUS_REGISTER_COUNT,
    FaultCode,
    RobotiqRequest,
    decode_request,
    encode_request,
    encode_status,
)
from twin.errors import UsageError
from twin.robot.interface import Gripper, GripperMode, GripperStatus, MotionStatus

log = logging.getLogger(__name__)


def manual_status(st: GripperStatus) -> GripperStatus:
    """The status image as the 3-Finger manual's register tables and Modbus TCP example show it:
    gSTA (motion) and the object-status bytes gDTA/B/C/S are only meaningful with gGTO = 1, and
    the device reports them as 0 otherwise (activating 0x11 0x00, activated 0x31 0x00; with a
    go-to 0x39 0xC0 while moving, 0xF9 0xFF at the request, 0xB9 0xEA when all fingers stopped on
    an object while closing). Applied to every backend's status before it is encoded."""
    if st.go_to and st.activated and st.init_status == 3:
        return st
    return replace(st, motion=MotionStatus.MOVING, detection=(0, 0, 0, 0))


FC_READ_INPUT, FC_WRITE_SINGLE, FC_WRITE_MULTIPLE = 4, 6, 16


class ModbusGripperServer:
    """Serve ``backend`` as a Robotiq 3F on ``host:port`` from a background asyncio thread."""

    def __init__(
        self,
        backend: Gripper,
        host: str = "127.0.0.1",
        port: int = 502,
        lock: threading.Lock | None = None,
        update_hz: float = 100.0,
    ) -> None:
        if not isinstance(port, int) or not 0 <= port <= 65535:
            raise UsageError(f"Modbus port must be an integer in 0..65535, got {port!r}")
        if not 1.0 <= update_hz <= 1000.0:
            raise UsageError(f"update_hz must be in [1, 1000] Hz, got {update_hz!r}")
        self.backend, self.host, self.port = backend, host, port
        self.lock = lock or threading.Lock()
        self.update_hz = update_hz
        self.writes_received = 0  # FC16/FC06 requests that reached the device
        self.reads_received = 0  # FC04 requests
        self.backend_errors: list[str] = []
        self._req = RobotiqRequest()
        self._req_regs = encode_request(self._req)
        self._status_regs = [0] * STATUS_REGISTER_COUNT
        self._fault: int | None = None
        self._stall = self._stalled = False
        self._want_mode: GripperMode | None = None  # rMOD still to apply once gIMC = 3
        self._pending: tuple[int, int, int] | None = None  # go-to (p, v, f) still to send
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server: ModbusTcpServer | None = None
        self._thread: threading.Thread | None = None

    # -- life cycle ----------------------------------------------------------------------------
    def start(self, timeout_s: float = 5.0) -> ModbusGripperServer:
        """Bind and serve; returns once listening. Raises `UsageError` if the port is taken."""
        started: Future[None] = Future()
        self._thread = threading.Thread(target=self._run, args=(started,), daemon=True)
        self._thread.name = f"modbus-gripper-{self.port}"
        self._thread.start()
        try:
            started.result(timeout=timeout_s)
        except OSError as exc:
            raise UsageError(f"cannot serve Modbus on {self.host}:{self.port}: {exc}") from None
        return self

    def stop(self) -> None:
        if self._loop is not None and self._loop.is_running():
            self._call(self._shutdown())
            self._loop.call_soon_threadsafe(self._loop.stop)
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    def __enter__(self) -> ModbusGripperServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def request(self) -> RobotiqRequest:
        """The request image last written by a client."""
        return self._req

    # -- fault injection -----------------------------------------------------------------------
    def inject_fault(self, code: int) -> None:
        """Report gFLT = ``code`` until the next reset (rACT = 0); forwarded to the backend too
        when it has ``inject_fault``."""
        code = int(code)
        if not 0 <= code <= 255:
            raise UsageError(f"fault code must be a byte 0..255, got {code}")
        self._fault = code
        if hasattr(self.backend, "inject_fault"):
            with self.lock:
                self._guard("inject_fault", self.backend.inject_fault, code)

    def stall_activation(self, stall: bool = True) -> None:
        """While set, activation requests never complete (gIMC stays 1)."""
        self._stall = stall

    def drop_connections(self) -> int:
        """Close every client socket (clients see the link drop); returns how many."""
        async def drop() -> int:
            assert self._server is not None
            conns = list(self._server.active_connections.values())
            for conn in conns:
                conn.close()
            return len(conns)
        return int(self._call(drop()))

    def set_offline(self, offline: bool = True) -> None:
        """Offline: close the listener and all clients (connects are refused); online: listen."""
        async def switch() -> None:
            assert self._server is not None
            if offline:
                self._server.close()
            elif not await self._server.listen():
                raise OSError(f"cannot listen on {self.host}:{self.port} again")
        self._call(switch())

    # -- the asyncio side ----------------------------------------------------------------------
    def _call(self, coro: Any, timeout_s: float = 5.0) -> Any:
        assert self._loop is not None
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(timeout_s)

    def _run(self, started: Future[None]) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            loop.run_until_complete(self._serve())
        except Exception as exc:  # reported to start()
            started.set_exception(OSError(str(exc)))
            loop.close()
            return
        started.set_result(None)
        loop.run_forever()
        loop.close()

    async def _serve(self) -> None:
        regs = DataType.REGISTERS
        device = SimDevice(
            id=0,  # every unit id
            simdata=(
                [SimData(0, values=False, datatype=DataType.BITS)],
                [SimData(0, values=False, datatype=DataType.BITS)],
                [SimData(0, count=REQUEST_REGISTER_COUNT, values=0, datatype=regs)],
                [SimData(0, count=STATUS_REGISTER_COUNT, values=0, datatype=regs)],
            ),
            action=self._action,
        )
        self._server = ModbusTcpServer(device, address=(self.host, self.port))
        await self._server.serve_forever(background=True)
        self._refresh()
        self._ticker = asyncio.get_running_loop().create_task(self._tick())

    async def _shutdown(self) -> None:
        self._ticker.cancel()
        if self._server is not None:
            await self._server.shutdown()

    async def _tick(self) -> None:
        loop = asyncio.get_running_loop()
        period, t_next = 1.0 / self.update_hz, loop.time()
        while True:
            t_next += period
            await asyncio.sleep(max(t_next - loop.time(), 0.0))
            self._refresh()

    async def _action(
        self,
        function_code: int,
        start_address: int,
        address: int,
        count: int,
        registers: list[int],
        values: list[int] | list[bool] | None,
    ) -> None:
        """pymodbus's datastore hook: serve status reads, decode and forward request writes."""
        if function_code == FC_READ_INPUT:
            self.reads_received += 1
            registers[:STATUS_REGISTER_COUNT] = self._status_regs
        elif function_code in (FC_WRITE_SINGLE, FC_WRITE_MULTIPLE) and values is not None:
            self.writes_received += 1
            image = list(self._req_regs)
            image[address - start_address : address - start_address + count] = [
                int(v) for v in values
            ]
            self._req_regs = image
            self._forward(decode_request(image))
            self._refresh()  # the next read shows the request's effect (no stale pre-write image)

    # -- request edges -> backend --------------------------------------------------------------
    def _guard(self, what: str, fn: Any, *args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except Exception as exc:  # the device keeps serving
            self.backend_errors.append(f"{what}: {exc}")
            log.warning("gripper backend %s failed: %s", what, exc)
            return None

    def _forward(self, req: RobotiqRequest) -> None:
        """Turn the edges of a new request image into (deferred) backend calls."""
        prev, self._req, b = self._req, req, self.backend
        with self.lock:
            if not req.activate:
                if prev.activate:
                    self._fault, self._stalled = None, False
                    self._want_mode, self._pending = None, None
                    if hasattr(b, "reset"):
                        self._guard("reset", b.reset)
                return
            if not prev.activate:
                self._stalled = self._stalled or self._stall
                if self._stalled:
                    return
                self._guard("activate", b.activate, timeout_s=0.0)
                self._want_mode = req.mode  # the device activates into rMOD
            if self._stalled:
                return
            if not req.go_to:
                self._pending = None
                if prev.go_to and hasattr(b, "stop"):
                    self._guard("stop", b.stop)
                return
            self._want_mode = req.mode
            cmd = (req.position[0], req.speed[0], req.force[0])
            if not prev.go_to or req.mode != prev.mode or cmd != (
                prev.position[0], prev.speed[0], prev.force[0]
            ):
                self._pending = cmd
            self._reconcile()

    def _reconcile(self, st: GripperStatus | None = None) -> None:
        """(Lock held.) Once the backend is ready (gIMC = 3): change its mode to rMOD if needed,
        then send the pending go-to — the device's "action delayed" behaviour (gFLT 5 / 6)."""
        if self._want_mode is None and self._pending is None:
            return
        st = st or self._guard("status", self.backend.status)
        if st is None or st.init_status != 3:
            return
        if self._want_mode is not None and st.mode != self._want_mode:
            ok = self._guard("set_mode", self.backend.set_mode, self._want_mode, timeout_s=0.0)
            if ok is None:
                self._want_mode = self._pending = None  # refused: do not retry every tick
            return
        self._want_mode = None
        if self._pending is not None:
            self._guard("move", self.backend.move, *self._pending, wait=False)
            self._pending = None

    def _refresh(self) -> None:
        """Rebuild the status image from the backend plus the register-level state."""
        if not self.lock.acquire(timeout=0.05):
            return  # physics holds the lock: keep serving the previous image, as a late update
        try:
            st = self._guard("status", self.backend.status)
            if st is not None and (self._want_mode is not None or self._pending is not None):
                self._reconcile(st)
        finally:
            self.lock.release()
        if st is None:
            return
        req = self._req
        if not req.activate and not hasattr(self.backend, "reset"):
            st = replace(st, activated=False, init_status=0, go_to=False)
        elif self._stalled:
            st = replace(
                st, activated=True, init_status=1, motion=MotionStatus.MOVING,
                detection=(0, 0, 0, 0),
            )
        fault = st.fault
        if not req.activate and req.go_to:
            fault = FaultCode.ACTIVATION_BIT_NOT_SET
        elif self._fault is not None:
            fault = self._fault
        elif self._pending is not None and not fault:
            busy = st.init_status == 1 or self._stalled
            fault = FaultCode.ACTIVATION_DELAYED if busy else FaultCode.MODE_CHANGE_DELAYED
        self._status_regs = encode_status(manual_status(replace(st, fault=int(fault))))

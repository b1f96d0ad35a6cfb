"""`TwinServer`: the twin as hardware — one process serving a seeded twin over the real protocols.

It builds `twin.skill.rig.Rig` for ``scenario`` / ``seed`` and serves

* the UR controller (`hardware.emulate.ur_controller.URControllerEmulator`) on RTDE 30004,
  dashboard 29999 and script 30003, its arm being the twin's `SimArm` (`hardware.emulate.twin_backend`);
* the Robotiq 3F (`hardware.emulate.modbus_gripper.ModbusGripperServer`) on Modbus 502, backed
  by the twin's `SimGripper`;
* the twin's world state (`hardware.emulate.twin_state.TwinStateServer`) on 30100: true boxes, depth
  frames of the overhead camera — the emulated cell's "camera".

A physics thread steps the scene at ``realtime_factor`` × real time whenever no blocking motion
runs; a motion steps it itself (one lock, one stepping thread at a time: `twin_backend.Pacer`).
Depth frames are rendered by one render thread whose MuJoCo renderer is made before the
controller starts streaming: making a renderer holds the interpreter lock for ~0.3 s, which
would stall the 500 Hz state stream mid-episode.
An object that lands in the bin (inside its walls, below their rim) is taken out of the
cell, as the in-process removal does after a successful pick.

Fault injection: `protective_stop`, `drop_connection` (RTDE/dashboard/script), `gripper_fault`
(gFLT code), `stall_gripper_activation`, `gripper_offline`, `lose_object_at_next_lift`, now, after a
delay (`TwinServerProcess.call(..., delay_s=)`) or as the n-th arm motion from now starts
(`at_motion(n, name, *args)`: tied to the episode's progress, so a slow client still meets it mid-episode).
`TwinServerProcess` runs a `TwinServer` in a child process (required next to a ur_rtde client,
whose bindings hold the GIL while they block) and forwards these calls over a pipe.
"""

from __future__ import annotations

import logging
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from hardware.emulate.child_process import ChildServer, serve_in_child
from hardware.emulate.modbus_gripper import ModbusGripperServer
from hardware.emulate.twin_backend import Pacer, TwinArm, Yield
from hardware.emulate.twin_state import STATE_PORT, TwinStateServer, box_to_json
from hardware.emulate.ur_controller import ControllerConfig, URControllerEmulator
from twin.errors import UsageError
from twin.robot.servo import ServoParams
from twin.sim.offsets import PhysicsOffsets
from twin.sim.physics import TABLE_TOP_Z
from twin.skill.rig import Rig

log = logging.getLogger(__name__)

BIN_XY = ((-0.075, -0.755), (0.235, -0.445))  # inner walls of the bin (base frame, m)
BIN_RIM = 0.15  # m above the table top: the bin's walls
BIN_CHECK_S = 0.2  # s of sim time between bin checks
IDLE_CHUNK = 5  # physics steps per idle iteration


@dataclass(frozen=True)
class TwinServerConfig:
    scenario: str = "pyramid"
    seed: int = 0
    objects: int | None = None
    host: str = "127.0.0.1"
    rtde_port: int = 30004
    dashboard_port: int = 29999
    script_port: int = 30003
    modbus_port: int = 502
    state_port: int = STATE_PORT
    realtime_factor: float = 1.0
    rtde_versions: tuple[int, ...] = (1, 2)  # RTDE protocol versions accepted (fault injection: (1,))
    servo: ServoParams | None = None  # injected robot servo (latency, bandwidth): known truth for `replay`
    physics: PhysicsOffsets | None = None  # the offset cell (twin.sim.offsets): physics unlike the twin's

    def __post_init__(self) -> None:
        if not (np.isfinite(self.realtime_factor) and 0.1 <= self.realtime_factor <= 10.0):
            raise UsageError(f"realtime factor must be in [0.1, 10], got {self.realtime_factor!r}")
        ports = [self.rtde_port, self.dashboard_port, self.script_port, self.modbus_port, self.state_port]
        for p in ports:
            if not isinstance(p, int) or not 1 <= p <= 65535:
                raise UsageError(f"ports must be integers in 1..65535, got {p!r}")
        if len(set(ports)) != len(ports):
            raise UsageError(f"the five ports must differ, got {ports}")

    def ports(self) -> dict[str, int]:
        return {"rtde": self.rtde_port, "dashboard": self.dashboard_port, "script": self.script_port,
                "modbus": self.modbus_port, "state": self.state_port}


class TwinServer:
    """Build with a config, then `start` / `close` (or use as a context manager)."""

    def __init__(self, config: TwinServerConfig) -> None:
        self.config = cfg = config
        self.rig = Rig.build(cfg.scenario, cfg.seed, cfg.objects)
        self.rig.arm.set_servo(cfg.servo)
        if cfg.physics is not None:  # the offset cell: its pile settles again under its own physics
            cfg.physics.apply(self.rig.scene, self.rig.gripper)
            self.rig.scene.settle(max_time=2.0)
        self.scene = self.rig.scene
        self.lock = threading.Lock()
        self.pacer = Pacer(self.scene, self.lock, cfg.realtime_factor)
        self.scene.controllers.append(self.pacer)
        self.arm = TwinArm(self.rig.arm, self.rig.gripper, self.lock, self.pacer)
        ctrl = ControllerConfig(host=cfg.host, rtde_port=cfg.rtde_port, dashboard_port=cfg.dashboard_port,
                                script_port=cfg.script_port)
        self.controller = URControllerEmulator(self.arm, self.lock, ctrl)  # type: ignore[arg-type]
        self.controller.rtde.accepted_versions = tuple(cfg.rtde_versions)
        self.arm.on_collision = self._collided
        self.gripper = ModbusGripperServer(self.rig.gripper, cfg.host, cfg.modbus_port, self.lock)
        self.state = TwinStateServer(self._state_request, cfg.host, cfg.state_port)
        self.binned: list[str] = []
        self._render = ThreadPoolExecutor(max_workers=1, thread_name_prefix="twin-render")
        self._renderer: Any = None
        self._stop = threading.Event()
        self._physics = threading.Thread(target=self._physics_loop, name="twin-physics", daemon=True)
        self._next_bin_check = 0.0

    # life cycle ------------------------------------------------------------------------------
    def start(self) -> TwinServer:
        self._render.submit(self._make_renderer).result()  # before any stream runs: see the module docstring
        try:
            self.controller.start()
            self.gripper.start()
            self.state.start()
        except OSError as exc:
            self.close()
            raise UsageError(f"cannot serve on {self.config.host}: {exc}") from None
        self.pacer.anchor()
        self._physics.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self.controller.close()
        self.gripper.stop()
        self.state.close()
        if self._renderer is not None:
            self._render.submit(self._renderer.close).result()
        self._render.shutdown()
        if self._physics.is_alive():
            self._physics.join(timeout=2.0)

    def __enter__(self) -> TwinServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # physics ---------------------------------------------------------------------------------
    def _physics_loop(self) -> None:
        me = threading.get_ident()

        def check() -> None:
            if self.arm.active.is_set():
                raise Yield

        while not self._stop.is_set():
            if self.arm.active.is_set():
                time.sleep(0.001)
                continue
            with self.lock:
                self.pacer.checks[me] = check
                try:
                    self.scene.step(IDLE_CHUNK)
                except Yield:
                    pass
                except Exception:  # keep serving; the error is in the log
                    log.exception("twin physics step failed")
                    time.sleep(0.1)
                finally:
                    self.pacer.checks.pop(me, None)
                if self.scene.time >= self._next_bin_check:
                    self._next_bin_check = self.scene.time + BIN_CHECK_S
                    self._clear_bin()

    def _clear_bin(self) -> None:
        """(Lock held.) Take objects lying in the bin out of the cell."""
        (x0, y0), (x1, y1) = BIN_XY
        tcp = self.rig.arm.T_base_tcp()[:3, 3]
        for name in self.scene.present:
            p = self.scene.pos(name)
            if x0 < p[0] < x1 and y0 < p[1] < y1 and p[2] < TABLE_TOP_Z + BIN_RIM and np.linalg.norm(p - tcp) > 0.12:
                self.scene.delete(name)
                self.binned.append(name)

    # the world-state service -----------------------------------------------------------------
    def _state_request(self, req: dict[str, Any], ctx: dict[str, Any]) -> tuple[dict[str, Any], bytes | None]:
        op = req.get("op")
        sc = self.scene
        if op == "info":
            with self.lock:
                return {"scenario": self.config.scenario, "seed": self.config.seed, "objects": sc.object_names,
                        "target": self.rig.scenario.target, "removed": sorted(sc.removed), "lost": self.arm.lost,
                        "binned": list(self.binned), "sim_time": sc.time,
                        "realtime_factor": self.config.realtime_factor,
                        # the emulator's own record of its physics (an offset cell's factors), for datasets' metadata
                        "physics": self.config.physics.to_json() if self.config.physics is not None else None}, None
        if op == "boxes":
            with self.lock:
                return {"boxes": [box_to_json(b) for b in sc.true_boxes()], "removed": sorted(sc.removed),
                        "at_rest": sc.at_rest(), "sim_time": sc.time}, None
        if op == "pos":
            name = str(req.get("name"))
            if name not in sc.object_names:
                raise UsageError(f"unknown object {name!r}")
            with self.lock:
                return {"pos": sc.pos(name).tolist(), "present": name not in sc.removed}, None
        if op == "depth":
            return self._depth(ctx)
        raise UsageError(f"unknown op {op!r}; allowed: info, boxes, pos, depth")

    def _make_renderer(self) -> None:
        """(The render thread.) The renderer of the overhead camera, and one frame to warm it."""
        import mujoco

        from twin.perception.camera import CameraModel

        cam = CameraModel.from_mujoco(self.scene.model, self.scene.data, "overhead")
        self._renderer = mujoco.Renderer(self.scene.model, cam.height, cam.width)
        self._frame()

    def _frame(self) -> tuple[np.ndarray, Any]:
        """(The render thread.) One depth frame under the physics lock, and its camera."""
        from twin.perception.camera import CameraModel, render

        with self.lock:
            cam = CameraModel.from_mujoco(self.scene.model, self.scene.data, "overhead")
            frame = render(self._renderer, self.scene.data, cam)
        return frame.depth, cam

    def _depth(self, ctx: dict[str, Any]) -> tuple[dict[str, Any], bytes]:
        depth_m, cam = self._render.submit(self._frame).result()
        depth = np.ascontiguousarray(depth_m, dtype="<f4")
        reply = {"width": cam.width, "height": cam.height, "fx": cam.fx, "fy": cam.fy, "cx": cam.cx,
                 "cy": cam.cy, "T_base_cam": cam.T_base_cam.tolist(), "bytes": depth.nbytes}
        return reply, depth.tobytes()

    # fault injection -------------------------------------------------------------------------
    def protective_stop(self) -> None:
        self.controller.protective_stop()

    def drop_connection(self, refuse_s: float = 0.0) -> None:
        self.controller.drop_connection(refuse_s)

    def gripper_fault(self, code: int) -> None:
        self.gripper.inject_fault(code)

    def stall_gripper_activation(self, stall: bool = True) -> None:
        self.gripper.stall_activation(stall)

    def gripper_offline(self, offline: bool = True) -> None:
        self.gripper.set_offline(offline)

    def _collided(self, message: str) -> None:
        """A motion the twin found blocked: the controller's protective stop, with the reason."""
        self.controller.messages.append(f"protective stop: {message}")
        self.controller.protective_stop()

    def unlock_protective_stop(self) -> bool:
        return self.controller.unlock_protective_stop()

    def lose_object_at_next_lift(self) -> None:
        self.arm.lose_object_at_next_lift = True

    def at_motion(self, n: int, name: str, *args: Any) -> None:
        """Run fault ``name(*args)`` as the ``n``-th arm motion from now starts (n >= 1): a fault that
        lands inside the episode however slowly the client gets there (a delay in seconds would not)."""
        if name not in _FAULTS or int(n) < 1:
            raise UsageError(f"at_motion takes n >= 1 and a fault in {sorted(_FAULTS)}, got {n}, {name!r}")
        self.arm.at_motion.append((int(n), lambda: getattr(self, name)(*args)))

    def info(self) -> dict[str, Any]:
        c = self.controller
        with self.lock:
            q = self.rig.arm.actual_q().tolist()
            grip = self.rig.gripper.status()
            present = self.scene.present
        return {"config": asdict(self.config), "sim_time": self.scene.time, "robot_mode": int(c.robot_mode),
                "safety_mode": int(c.safety_mode), "runtime_state": int(c.runtime_state), "messages": list(c.messages),
                "actual_q": q, "gripper_position": list(grip.position), "gripper_fault": grip.fault,
                "gripper_writes": self.gripper.writes_received, "present": present, "lost": list(self.arm.lost),
                "binned": list(self.binned), "stream_packages": [s.sent_packages for s in c.rtde.sessions],
                "commands": list(c.program.commands) if c.program else []}


# ---- the server in a child process ---------------------------------------------------------
_FAULTS = frozenset({"protective_stop", "drop_connection", "gripper_fault", "stall_gripper_activation",
                     "gripper_offline", "lose_object_at_next_lift"})
_CALLS = _FAULTS | {"unlock_protective_stop", "info", "at_motion"}


def _child(conn: Any, config: TwinServerConfig) -> None:
    serve_in_child(conn, lambda: TwinServer(config).start(), lambda server: server.info())


class TwinServerProcess(ChildServer):
    """`TwinServer` in a spawned child; every call has a timeout (a wedged child raises)."""

    def __init__(self, config: TwinServerConfig, timeout_s: float = 60.0) -> None:
        self.config = config
        super().__init__(_child, (config,), _CALLS | {"info"}, "twin server", timeout_s, start_error=UsageError)

    def start(self) -> TwinServerProcess:
        super().start()
        return self

    def __enter__(self) -> TwinServerProcess:
        return self.start()

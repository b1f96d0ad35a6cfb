"""`clutternav run`: ClutterNav episodes on the robot (or its emulator) with the twin's prediction.

Wiring only: `hardware.drivers.ur_arm.URArm` + `hardware.drivers.robotiq3f.Robotiq3F`, wrapped by
`hardware.episode.shadow` (the twin predicts every command), the world from `hardware.episode.world` (the
emulated cell's world state, or a calibrated RealSense; with ``--dry-run`` the twin itself,
`twin.rl.world.SimWorld`), `hardware.episode.cell_env.CellEnv` run by the one episode loop
`twin.rl.episode.run_episode`, and a Rerun recording (`hardware.episode.episode_log`; its folder is
created, as ``demo`` does). The arm's planner (`hardware.drivers.planner.TwinPlanner.for_cell`)
plans around the boxes the policy sees, never around the twin's simulated poses. Faults and bad
input: one line, exit code 2, the recording closed with everything logged up to the fault.
``--dataset DIR`` also writes the episode as a LeRobot v3 dataset, its frames from the robot
side (`hardware.episode.dataset_capture`); written after the episode, and after a fault too: the
frames and removals up to it, the record ``end: fault`` (exit code 2 all the same).
"""

from __future__ import annotations

import argparse
import logging
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

DATASET_FPS = 2.0  # frames per second of robot time, as the twin's episodes (`twin.dataset.capture`)
HARDWARE_POLICIES = ("clutternav", "clutternav_exposure", "random", "conservative", "geometric")


def add_args(p: argparse.ArgumentParser) -> None:
    """Run ClutterNav episodes through URArm + Robotiq3F (real robot or `clutternav emulate`)."""
    from twin import args as types
    from twin.sim.scenarios import SCENARIOS

    p.add_argument("--robot", type=types.non_empty, required=True,
                   help="UR controller address (ports 30004/29999/30003)")
    p.add_argument("--gripper", type=types.non_empty, required=True, help="Robotiq 3F Modbus TCP address")
    p.add_argument("--gripper-port", type=types.port, default=502)
    p.add_argument("--camera", choices=("realsense", "twin"), required=True)
    p.add_argument("--state-port", type=types.port, default=30100,
                   help="the emulator's world-state port (--camera twin)")
    p.add_argument("--source", choices=("truth", "perception"), default=None,
                   help="observation: the twin's true boxes or perception on depth (default: truth with "
                        "--camera twin, perception with realsense)")
    p.add_argument("--calibration", default=None, help="camera-to-base calibration JSON (--camera realsense)")
    p.add_argument("--scenario", type=types.choice(SCENARIOS, "scenario"), default=None,
                   help="scenario of the twin prediction (default: the emulator's)")
    p.add_argument("--seed", type=types.seed, default=0)
    p.add_argument("--objects", type=int, default=None)
    p.add_argument("--policy", default="clutternav", help=f"one of: {', '.join(HARDWARE_POLICIES)}")
    p.add_argument("--weights", default=None, help="critic file (default: the shipped physical critic)")
    p.add_argument("--max-steps", type=types.int_range(1, 1000), default=40)
    p.add_argument("--recover", action="store_true", help="unlock protective stops and go on")
    from hardware.drivers.envelope import UR5E_TCP_SPEED

    p.add_argument("--max-tcp-speed", type=types.float_range(0, UR5E_TCP_SPEED, lo_open=True, unit="m/s"), default=0.5,
                   help=f"m/s; the safety envelope's TCP speed cap (0 < v <= {UR5E_TCP_SPEED:g}, the UR5e's TCP speed)")
    p.add_argument("--dry-run", action="store_true", help="plan and log every motion, send nothing")
    p.add_argument("--rrd", default=None, help="Rerun recording: real/ and twin/ side by side")
    p.add_argument("--timeout", type=types.float_range(0.1, 60, unit="s"), default=3.0,
                   help="s; the bound of every network step (connect, handshake, reply), 0.1..60")
    p.add_argument("--robot-params", default=None,
                   help="servo parameters fitted by `clutternav replay` (.json): the twin predicts with them")
    p.add_argument("--rtde-log", default=None,
                   help="ur_rtde file recording of the run (.csv: timestamp, target_q, actual_q) for `replay`")
    p.add_argument("--dataset", default=None,
                   help="also write the episode as a LeRobot v3 dataset (a new folder): frames of the robot's own "
                        "readings (RTDE, Modbus, the camera), removals with their features and outcomes")
    p.add_argument("--json", action="store_true")
    from twin.commands.skill_args import add_skill_args

    add_skill_args(p)


class _EchoGripper:
    """The dry run's gripper: sends nothing, reports the twin's predicted status."""

    def __init__(self, twin: Any) -> None:
        self.twin = twin

    def activate(self, timeout_s: float = 5.0) -> Any:
        return self.twin.gripper.status()

    def set_mode(self, mode: Any, timeout_s: float = 5.0) -> Any:
        return self.twin.gripper.status()

    def move(self, position: int, speed: int = 255, force: int = 150, wait: bool = True, timeout_s: float = 5.0) -> Any:
        return self.twin.gripper.status()

    def status(self) -> Any:
        return self.twin.gripper.status()

    def close(self) -> None:
        pass


def _twin_tcp_offset(rig: Any) -> tuple[float, ...]:
    """The twin's TCP in the flange frame (UR pose) — the ``tcp_offset`` URArm must use."""
    from twin.geometry.transforms import T_to_pose
    from twin.robot.ur_kinematics import fk_dh

    T = np.linalg.inv(fk_dh(rig.arm.actual_q())) @ rig.arm.T_base_tcp()
    return tuple(float(round(v, 6)) for v in T_to_pose(T))


def _build_twin(scenario: str | None, seed: int, objects: int | None) -> Any:
    from twin.skill.rig import Rig

    if scenario is not None:
        return Rig.build(scenario, seed, objects)
    rig = Rig.build("stack", 0, 1)  # an empty cell: the twin predicts the robot only
    rig.scene.delete(rig.scene.object_names[0])
    return rig


def _policy(args: argparse.Namespace) -> Any:
    from policies.registry import READS_CRITIC, make_policy
    from twin.errors import UsageError
    from twin.rl.env import RemovalEnv

    if args.policy not in HARDWARE_POLICIES:
        raise UsageError(f"policy {args.policy!r} cannot run on hardware; allowed: {', '.join(HARDWARE_POLICIES)}")
    critic = None
    if args.policy in READS_CRITIC:
        from policies.weights import load_critic, shipped_weights

        critic, _ = load_critic(args.weights or shipped_weights("physical"))
    return make_policy(args.policy, critic, RemovalEnv(mode="physical"))


def run(args: argparse.Namespace) -> dict[str, Any]:
    from hardware.drivers.envelope import SafetyEnvelope
    from hardware.drivers.planner import TwinPlanner
    from hardware.drivers.robotiq3f import GripperError, Robotiq3F, Robotiq3FConfig
    from hardware.drivers.ur_arm import URArm, URArmConfig
    from hardware.episode.cell_env import CellConfig, CellEnv, HardwareFault
    from hardware.episode.shadow import PredictedArm, PredictedGripper, Tracking
    from twin.errors import UsageError
    from twin.geometry.transforms import pose_to_T
    from twin.io import check_writable, output_file
    from twin.rl.episode import run_episode

    logging.basicConfig(level=logging.WARNING)
    source = args.source or ("truth" if args.camera == "twin" else "perception")
    if source == "truth" and args.camera != "twin":
        raise UsageError("--source truth needs --camera twin (a real cell has no ground truth)")
    if args.camera == "realsense" and not args.calibration:
        raise UsageError("--camera realsense needs --calibration FILE (camera-to-base transform)")
    if args.max_steps < 1:
        raise UsageError(f"--max-steps must be >= 1, got {args.max_steps}")
    if not 0.1 <= args.timeout <= 60:
        raise UsageError(f"--timeout must be in [0.1, 60] s, got {args.timeout}")
    if not args.max_tcp_speed > 0:
        raise UsageError(f"--max-tcp-speed must be > 0 m/s, got {args.max_tcp_speed}")
    if args.rtde_log is not None and args.dry_run:
        raise UsageError("--rtde-log records the controller's stream of a real run; --dry-run sends nothing and "
                         "has none to record (drop one of them)")
    from twin.commands.skill_args import skill_from_args

    skill_params, predict = skill_from_args(args)
    if predict is not None and predict.mode != "shadow":
        raise UsageError("--predict on hardware runs on a shadow twin of the observed boxes: use --predict-mode shadow")
    if args.rtde_log is not None:
        check_writable(args.rtde_log, ".csv", what="--rtde-log")
    _check_dataset(args)
    if args.robot_params is not None:  # read now: a bad (or never-written FIFO) file stops nothing half-way
        from hardware.episode.gripper_speed import load_gripper_speed
        from hardware.episode.identify import load_params

        load_params(args.robot_params)
        load_gripper_speed(args.robot_params)
    policy = _policy(args)
    rrd = output_file(args.rrd, ".rrd", what="--rrd") if args.rrd else None  # its folder created, as demo does
    cleanup: list[Any] = []
    calibration = None
    client = None
    info: dict[str, Any] = {}  # the emulator's world-state answer (none on a real cell)
    if args.camera == "realsense":
        from hardware.drivers.calibration import load_calibration

        calibration = load_calibration(args.calibration)
        twin = _build_twin(args.scenario, args.seed, args.objects)
    elif not args.dry_run:
        client, info = _state_client(args)
        cleanup.append(client)
        twin = _build_twin(args.scenario or str(info["scenario"]), args.seed if args.scenario else int(info["seed"]),
                           args.objects if args.scenario else len(info["objects"]))
    else:
        twin = _build_twin(args.scenario or "pyramid", args.seed, args.objects)
    _load_robot_params(args, twin)
    # The controller's own stream (ur_rtde file recording: timestamp, target_q, actual_q): to
    # --rtde-log, and into the .rrd (`clutternav replay RUN.rrd` identifies the servo from it).
    stream_csv: Path | None = None
    stream_tmp: Path | None = None
    tcp_offset = _twin_tcp_offset(twin)
    tracking = Tracking(pose_to_T(np.array(tcp_offset)))
    ur = URArm(URArmConfig(host=args.robot, tcp_offset=tcp_offset, connect_timeout_s=args.timeout,
                           position_tol=0.005, joint_tol=0.01),
               envelope=SafetyEnvelope(max_tcp_speed=args.max_tcp_speed), dry_run=args.dry_run,
               dry_run_q0=twin.arm.actual_q(), planner=TwinPlanner.for_cell(twin.arm.ik.home_q))
    recorder = None
    log = None
    grip: Any = None
    frames: Any = None
    capture: Any = None
    faulted = ""  # the fault that stopped the episode, when a dataset is being recorded
    try:
        try:
            ur.connect()
        except ConnectionError as exc:
            raise UsageError(f"robot {args.robot}: {' '.join(str(exc).split())}") from None
        except RuntimeError as exc:  # ur_rtde: RTDE handshake refused (protocol version, variables)
            raise UsageError(f"robot {args.robot}: RTDE setup failed (protocol version mismatch or unsupported "
                             f"controller): {' '.join(str(exc).split())[:200]}") from None
        cleanup.append(ur)
        if not args.dry_run and (args.rtde_log is not None or rrd is not None):
            if args.rtde_log is not None:
                stream_csv = Path(args.rtde_log)
            else:  # a temporary file, removed on the way out (also on a fault or Ctrl-C)
                fd, name = tempfile.mkstemp(prefix="clutternav-rtde-", suffix=".csv")
                os.close(fd)
                stream_csv = stream_tmp = Path(name)
            ur.start_recording(str(stream_csv))
        if args.dry_run:
            grip = _EchoGripper(twin)
        else:
            grip = Robotiq3F(Robotiq3FConfig(args.gripper, args.gripper_port, timeout_s=min(args.timeout, 5.0)))
            try:
                grip.connect()
                cleanup.append(grip)
                grip.activate(timeout_s=5.0)
                grip.set_mode("pinch", timeout_s=5.0)
            except GripperError as exc:
                raise UsageError(f"gripper {args.gripper}:{args.gripper_port}: {exc}") from None
        world = _world(args, source, twin, client, calibration, ur, cleanup)
        if rrd is not None:
            from hardware.episode.episode_log import EpisodeLog
            from twin.viz import Recorder, recording_blueprint

            recorder = Recorder(rrd, application_id="clutternav_hardware", blueprint=recording_blueprint("run"))
            recorder.open()
            log = EpisodeLog(recorder.stream, twin, tracking.T_flange_tcp)
            log.event("episode start", robot=args.robot, camera=args.camera, dry_run=args.dry_run)
        time_scale = getattr(world, "time_scale", 1.0)
        if args.dataset:
            frames, capture = _dataset_capture(args, ur, grip, world, time_scale)
            if info.get("physics"):  # the emulator's record of its offset cell
                capture.meta["physics"] = info["physics"]
        arm = PredictedArm(ur, twin, tracking, time_scale=time_scale, on_motion=log.motion if log else None)
        gripper = PredictedGripper(grip, twin, tracking, on_status=log.gripper if log else None)
        env = CellEnv(world, arm, gripper, CellConfig(max_steps=args.max_steps, recover=args.recover, predict=predict,
                                                      sync_twin=not args.dry_run), skill_params,
                      on_observe=_chain(log.observation if log else None, frames.observed if frames else None),
                      on_phase=(lambda ph: log.event(f"phase {ph}")) if log else None)  # type: ignore[union-attr]
        try:
            result = run_episode(
                env, policy, args.policy, world.scenario_name, world.scenario_seed, max_steps=args.max_steps,
                on_step=_chain((lambda e, r: log.event(f"step: {r.object} {r.outcome['outcome']}")) if log else None,  # type: ignore[union-attr]
                               capture.on_step if capture else None),
                on_start=capture.on_start if capture else None, before_step=capture.before_step if capture else None)
        except HardwareFault as exc:
            if log is not None:
                log.event(f"fault: {exc}", "ERROR")
            if capture is None:
                raise HardwareFault(f"episode stopped: {exc}") from None
            faulted = str(exc)  # the frames up to the fault are written below, once the links are closed
        if not faulted:
            report = tracking.report()
            if log is not None:
                log.event("episode end", success=result.success, removals=result.removals)
    finally:
        if frames is not None:
            frames.stop()  # before the links close
        if recorder is not None and recorder.is_open:
            if stream_csv is not None and log is not None:
                _log_controller_stream(ur, stream_csv, log)
            polls = getattr(grip, "status_log", None)
            if polls:
                from hardware.episode.gripper_speed import log_gripper_stream

                log_gripper_stream(recorder.stream, list(polls))
            recorder.close()  # the recording is kept, complete, also after a fault
        if stream_tmp is not None:
            stream_tmp.unlink(missing_ok=True)
        for item in reversed(cleanup):
            try:
                item.close()
            except Exception as exc:  # closing must not hide the fault
                logging.getLogger(__name__).warning("close failed: %s", exc)
    if faulted:  # a dataset of the episode up to the fault (its record says so), then the fault itself
        from twin.dataset.writer import write_dataset

        write_dataset([capture.finish_faulted(env, faulted, world.scenario_name, world.scenario_seed, args.policy)],
                      Path(args.dataset))
        raise HardwareFault(f"episode stopped: {faulted} (the episode up to the fault: {args.dataset})")
    out = result.to_json(with_steps=True)
    out["tracking"] = report
    out["dry_run"] = bool(args.dry_run)
    out["planned_motions"] = len(ur.planned)
    out["planned"] = [{"kind": m.kind, "target": [round(v, 6) for v in m.target],
                       "q_end": [round(v, 6) for v in m.q_end], "duration_s": round(m.duration_s, 4),
                       "controller_ik_diff_rad": m.controller_ik_diff} for m in ur.planned]
    diffs = [m.controller_ik_diff for m in ur.planned if m.controller_ik_diff is not None]
    out["controller_ik_max_diff_rad"] = max(diffs) if diffs else None
    if rrd is not None:
        out["rrd"] = str(rrd)
    if capture is not None:
        from twin.dataset.writer import write_dataset

        if frames.error:  # the sampling stopped on a failed read; the frames before it are kept
            capture.meta["frames_error"] = frames.error
        t_write = time.perf_counter()
        out["dataset"] = write_dataset([capture.finish(env, result)], Path(args.dataset))
        out["dataset"].update(write_s=round(time.perf_counter() - t_write, 3), capture_s=round(frames.busy_s, 3),
                              source=capture.source)
    if not args.json:
        t = report
        print(f"{result.scenario} seed {result.scenario_seed}, target {result.target}: "
              f"{'reached' if result.success else 'not reached'} after {result.attempts} attempts "
              f"({result.removals} removed, failures {result.failures}); "
              f"disturbance {result.disturbance_m * 100:.2f} cm")
        if t["joint_rms_rad"] is not None:
            print(f"twin tracking: joint RMS {t['joint_rms_rad']:.4f} rad (max {t['joint_max_rad']:.4f}), "
                  f"TCP RMS {t['tcp_rms_mm']:.2f} mm (max {t['tcp_max_mm']:.2f}) over {t['motions']} motions; "
                  f"gripper disagreements {len(t['gripper_disagreements'])} of {t['gripper_checks']}")
        if rrd is not None:
            print(f"recording: {rrd}")
        if capture is not None:
            d = out["dataset"]
            print(f"dataset: {args.dataset} ({d['frames']} frames, {d['bytes'] / 1e6:.2f} MB, source "
                  f"{capture.source})")
    return out


def _chain(*hooks: Any) -> Any:
    """One hook calling each of ``hooks`` that is set, in order (None when none is)."""
    live = [h for h in hooks if h is not None]

    def call(*a: Any) -> None:
        for h in live:
            h(*a)

    return call if live else None


def _check_dataset(args: argparse.Namespace) -> None:
    """``--dataset``: a new, writable folder; refused with ``--dry-run`` (nothing is measured)."""
    if not args.dataset:
        return
    from twin.errors import UsageError
    from twin.io import check_out_dir

    if args.dry_run:
        raise UsageError("--dataset records what the robot measured; --dry-run sends nothing and measures nothing "
                         "(twin episodes: clutternav demo --dataset DIR)")
    check_out_dir(args.dataset, what="--dataset", new=True)


def _dataset_capture(args: argparse.Namespace, ur: Any, grip: Any, world: Any, time_scale: float) -> tuple[Any, Any]:
    """The robot-side frame source (`hardware.episode.dataset_capture`) and the episode's capture:
    its ``source`` the world's kind (the world-state service exists only on the emulator:
    ``emulated``; a camera cell: ``real``), no replay sidecar (a cell's physics state is not known)."""
    from hardware.episode.dataset_capture import CellFrames
    from twin.dataset.capture import EpisodeCapture

    colour = getattr(world, "colour", None) is not None
    frames = CellFrames(ur.actual_q, ur.target_q, grip.status, world.camera_images, fps=DATASET_FPS,
                        time_scale=time_scale, colour=colour)
    capture = EpisodeCapture(world.cell_kind, fps=DATASET_FPS, sidecar=False, frame_source=frames,
                             meta={"policy": args.policy, "robot": args.robot, "camera": args.camera,
                                   "replay": "none: a cell's physics state is not known (no sidecar)"})
    return frames, capture


def _state_client(args: argparse.Namespace) -> tuple[Any, dict[str, Any]]:
    """The emulated cell's world-state service and its first answer (both bounded by --timeout)."""
    from hardware.emulate.twin_state import TwinStateClient
    from twin.errors import UsageError

    try:
        client = TwinStateClient(args.robot, args.state_port, args.timeout)
    except ConnectionError as exc:
        raise UsageError(str(exc)) from None
    try:
        info = client.info()  # checked against the protocol's INFO_SCHEMA (a seed of -1 is refused there)
    except ConnectionError as exc:
        client.close()
        raise UsageError(" ".join(str(exc).split())) from None
    return client, info


def _world(args: argparse.Namespace, source: str, twin: Any, client: Any, calibration: Any, ur: Any,
           cleanup: list[Any]) -> Any:
    """What the episode observes and scores: the twin itself (--dry-run), the emulated cell's
    world state (--camera twin) or a calibrated RealSense (--camera realsense)."""
    if args.dry_run:
        from twin.rl.observe import Observer
        from twin.rl.world import SimWorld

        return SimWorld(twin.scenario, Observer(twin.scene, source))
    if client is not None:
        from hardware.episode.world import EmulatedWorld

        return EmulatedWorld(source=source, robot_q=ur.actual_q, client=client)
    from hardware.drivers.realsense import RealSenseSource
    from hardware.episode.bin_check import BinRegion
    from hardware.episode.world import CameraWorld

    cam = RealSenseSource(calibration).start()
    cleanup.append(cam)
    return CameraWorld(source="perception", robot_q=ur.actual_q, depth=cam.read, calibration=calibration,
                       colour=cam.colour, bin=BinRegion.from_model(twin.scene.model))


def _load_robot_params(args: argparse.Namespace, twin: Any) -> None:
    """``--robot-params``: the identified servo (and finger rate) in the twin's prediction."""
    if args.robot_params is None:
        return
    from hardware.episode.gripper_speed import load_gripper_speed
    from hardware.episode.identify import load_params
    from twin.robot.servo import residual

    twin.arm.set_servo(residual(load_params(args.robot_params)))  # on top of the twin's own servos
    fingers = load_gripper_speed(args.robot_params)
    if fingers is not None:  # the identified finger rate replaces the nominal one in the twin
        twin.gripper.rate_per_s = (fingers.rate_0, fingers.rate_255)


def _log_controller_stream(ur: Any, csv_path: Path, log: Any) -> None:
    """The finished ur_rtde recording into the run's .rrd (`hardware.episode.identify`); a stream
    too short to use is said in the recording's events, never a failure of the run."""
    from hardware.episode.identify import log_controller_stream, log_rows, read_rtde_csv
    from twin.errors import DataError

    ur.stop_recording()
    try:
        log_controller_stream(log.stream, log_rows(read_rtde_csv(csv_path)))
    except DataError as exc:
        log.event(f"controller stream not recorded: {exc}", "WARN")

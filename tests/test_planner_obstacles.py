"""The arm plans around the boxes the policy sees, on every world.

* On the emulated cell seen by its camera (perception), a box that perception reports where the
  twin has none — painted into the depth frames, as a real camera would see an object the twin
  does not know of — changes the arm's planned path: `URArm`'s planner
  (`hardware.drivers.planner.TwinPlanner.for_cell`) refuses a line through it, which it plans
  without it.
* A box the arm's prediction twin holds but perception does not report changes nothing: the real
  arm no longer plans around the twin's simulated poses (it did, with ``TwinPlanner.from_rig``).
* In truth mode on the in-process twin the arm plans, as before, around the live true poses.
* An obstacle set the planner cannot take — here a perceived box the arm stands inside — stops
  `clutternav run` with one line and exit code 2, and no motion is sent.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from loopback import free_port, fresh_host
from requires import require

from twin.perception.camera import CameraModel
from twin.robot.interface import MotionFailure, MotionResult
from twin.sim.physics import TABLE_TOP_Z

PHANTOM_XY, PHANTOM_SIDE, PHANTOM_TOP = (0.62, 0.30), 0.09, TABLE_TOP_Z + 0.30  # an empty spot of the pyramid's cell


def paint_box(depth: np.ndarray, cam: CameraModel, xy: tuple[float, float], side: float, z_top: float) -> np.ndarray:
    """``depth`` (m along the optical axis) with the top face of an axis-aligned box (``side`` m
    square, centred at ``xy``, top at base height ``z_top``) where it is nearer than the scene:
    each pixel's ray ``o + t·R·((u−cx)/fx, (v−cy)/fy, 1)`` meets the plane ``z = z_top`` at depth t."""
    v, u = np.mgrid[0: cam.height, 0: cam.width].astype(float)
    R, o = cam.T_base_cam[:3, :3], cam.T_base_cam[:3, 3]
    rays = np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones_like(u)], axis=-1) @ R.T
    t = (z_top - o[2]) / rays[..., 2]
    hit = o + t[..., None] * rays
    inside = (np.abs(hit[..., 0] - xy[0]) < side / 2) & (np.abs(hit[..., 1] - xy[1]) < side / 2) & (t > 0)
    out = depth.copy()
    nearer = inside & ~(np.isfinite(out) & (out < t))
    out[nearer] = t[nearer]
    return out


require("rtde_control")
HOST = fresh_host()


@pytest.fixture(scope="module")
def cell() -> Any:
    from hardware.emulate.twin_server import TwinServerConfig, TwinServerProcess

    cfg = TwinServerConfig("pyramid", 0, host=HOST, modbus_port=free_port(HOST), state_port=free_port(HOST),
                           realtime_factor=2.5)
    with TwinServerProcess(cfg) as server:
        yield server, cfg


def _line_through_the_phantom(ur: Any) -> MotionResult:
    """A straight line at 15 cm over the table across the phantom's spot (from 12 cm before it)."""
    start = np.array([PHANTOM_XY[0], PHANTOM_XY[1] - 0.12, TABLE_TOP_Z + 0.15, np.pi, 0.0, 0.0])
    end = start.copy()
    end[1] = PHANTOM_XY[1] + 0.12
    ur._q = ur.planner.ik.home_q.copy()  # a dry run's arm: start each case from the same joints
    assert ur.move_l(start, 0.25, 1.2).ok
    return ur.move_l(end, 0.25, 1.2)  # type: ignore[no-any-return]


def _dry_urarm(twin: Any) -> Any:
    from hardware.drivers.planner import TwinPlanner
    from hardware.drivers.ur_arm import URArm, URArmConfig

    planner = TwinPlanner.for_cell(twin.arm.ik.home_q)  # as `clutternav run` builds it
    return URArm(URArmConfig(host=HOST, tcp_offset=(0, 0, 0.2185, 0, 0, 0)), dry_run=True,
                 dry_run_q0=twin.arm.actual_q(), planner=planner).connect()


def test_a_perceived_box_where_the_twin_has_none_changes_the_planned_path(cell: Any) -> None:
    from hardware.emulate.twin_state import TwinStateClient
    from hardware.episode.world import EmulatedWorld
    from twin.skill.rig import Rig

    _, cfg = cell
    twin = Rig.build("pyramid", 0)
    ur = _dry_urarm(twin)
    with TwinStateClient(HOST, cfg.state_port) as client:
        seen = EmulatedWorld(source="perception", robot_q=ur.actual_q, client=client).observe()

        def phantom() -> tuple[np.ndarray, CameraModel]:
            depth, cam = client.depth()
            return paint_box(depth, cam, PHANTOM_XY, PHANTOM_SIDE, PHANTOM_TOP), cam

        world = EmulatedWorld(source="perception", robot_q=ur.actual_q, client=client)
        world._depth = phantom  # type: ignore[method-assign]  # the camera sees one more box
        with_phantom = world.observe()
    boxes = [b for b in seen.boxes if b is not None]
    more = [b for b in with_phantom.boxes if b is not None]
    extra = [b for b in more if np.linalg.norm(b.pos[:2] - PHANTOM_XY) < 0.03]
    assert len(more) == len(boxes) + 1 and len(extra) == 1  # perception reports it, and only it is new
    assert with_phantom.names[[b for b in with_phantom.boxes].index(extra[0])] is None  # the twin has no such box
    ur.obstacle_boxes = boxes
    planned = _line_through_the_phantom(ur)
    assert planned.ok, planned.message
    ur.obstacle_boxes = more
    refused = _line_through_the_phantom(ur)
    assert not refused.ok and refused.duration_s == 0.0  # planned around: refused before anything was sent
    assert refused.failure in (MotionFailure.COLLISION, MotionFailure.UNREACHABLE)


def test_a_box_only_the_prediction_twin_holds_changes_nothing() -> None:
    from hardware.episode.shadow import PredictedArm, Tracking
    from twin.geometry.transforms import pose_to_T
    from twin.sim.compose import ObjectSpec
    from twin.sim.scenarios import Scenario
    from twin.sim.scene import Scene
    from twin.skill.rig import Rig

    spec = ObjectSpec("only_in_the_twin", (PHANTOM_SIDE, PHANTOM_SIDE, PHANTOM_TOP - TABLE_TOP_Z),
                      (*PHANTOM_XY, (PHANTOM_TOP + TABLE_TOP_Z) / 2))
    scene = Scene.build([spec], sleep=True)
    scene.settle()
    twin = Rig.from_scenario(Scenario("twin", 0, scene, spec.name, True, 0.0))
    ur = _dry_urarm(twin)
    arm = PredictedArm(ur, twin, Tracking(pose_to_T(np.array([0, 0, 0.2185, 0, 0, 0]))))
    arm.obstacle_boxes = []  # perception sees nothing there
    assert _line_through_the_phantom(ur).ok  # the twin's box is not an obstacle of the real arm
    from hardware.drivers.planner import TwinPlanner

    ur.planner = TwinPlanner.from_rig(twin)  # what the real arm used to plan with: the twin's simulated poses
    assert not _line_through_the_phantom(ur).ok


def test_truth_mode_on_the_twin_plans_on_the_live_true_poses(monkeypatch: pytest.MonkeyPatch) -> None:
    import twin.robot.sim_arm as sim_arm
    from twin.rl.env import RemovalEnv
    from twin.robot.sim_arm import SimArm

    seen: list[tuple[bool, int]] = []
    true_poses = SimArm._true_obstacle_poses

    def spy(self: SimArm) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        poses = true_poses(self)
        seen.append((self.obstacle_boxes is None, len(poses)))
        return poses

    monkeypatch.setattr(sim_arm.SimArm, "_true_obstacle_poses", spy)
    env = RemovalEnv(mode="physical", source="truth")
    env.reset(seed=0, options={"scenario": "pyramid", "scenario_seed": 0})
    assert env.last is not None and env.scenario is not None
    top = int(max(np.flatnonzero(env.last.valid), key=lambda i: env.last.boxes[i].pos[2]))  # type: ignore[union-attr]
    out = env.remove_slot(top)
    assert out.success and seen and all(boxes_off for boxes_off, _ in seen)  # every plan: the live true poses
    assert seen[0][1] == len(env.scenario.scene.object_names)  # all present objects, the picked one ignored by name


def test_an_obstacle_set_the_arm_stands_inside_stops_run_before_any_motion(cell: Any, monkeypatch: pytest.MonkeyPatch,
                                                                           capsys: pytest.CaptureFixture[str]) -> None:
    """Perception reports a box where the arm's gripper is (as a camera whose calibration is off
    sees the robot itself: its own points then escape the self-filter) — injected into the
    observations of `clutternav run --camera twin --source perception`: the arm is inside that
    obstacle set, so nothing can be planned; one line, exit code 2, no motion sent."""
    from hardware.episode.world import EmulatedWorld
    from twin.cli import main
    from twin.geometry.box import Box
    from twin.rl.observe import perceived_observation

    server, cfg = cell
    observe = EmulatedWorld.observe
    around = Box("around_the_gripper", np.array([0.20, 0.35, 0.30]), np.array([0.2, 0.2, 0.3]),
                 np.array([1.0, 0.0, 0.0, 0.0]))  # the gripper's TCP at home is at (0.20, 0.35, 0.23)

    def seeing_the_robot(self: EmulatedWorld) -> Any:
        obs = observe(self)
        boxes = [b for b in obs.boxes if b is not None]
        names = obs.names[: len(boxes)]
        return perceived_observation([*boxes, around], [*names, None], obs.target_slot, obs.extras["cloud"])

    monkeypatch.setattr(EmulatedWorld, "observe", seeing_the_robot)
    code = main(["run", "--robot", HOST, "--gripper", HOST, "--gripper-port", str(cfg.modbus_port), "--state-port",
                 str(cfg.state_port), "--camera", "twin", "--source", "perception", "--policy", "geometric",
                 "--max-steps", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "inside an obstacle" in err[0], err
    commands = server.info()["commands"]  # of the control script this run uploaded
    assert commands and not {1, 2, 3, 4} & set(commands)  # ur_rtde's moveJ / moveL ids: no motion went out


def test_worlds_refuse_what_they_cannot_be(capsys: pytest.CaptureFixture[str]) -> None:
    """A world given a perception source without a camera, a real cell without a calibration or
    with a truth source: one line each, before anything moves."""
    import mujoco

    from hardware.episode.world import CameraWorld
    from twin.cli import main
    from twin.errors import UsageError
    from twin.rl.world import check_camera

    bare = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1 1 0.1' type='box'/></worldbody></mujoco>")
    with pytest.raises(UsageError, match="needs the depth camera"):
        check_camera(bare, "perception")
    check_camera(bare, "truth")  # the truth needs no camera
    frame = (np.zeros((4, 4)), CameraModel(4, 4, 2.0, 2.0, 1.5, 1.5))
    with pytest.raises(UsageError, match="needs a depth camera"):
        CameraWorld(calibration=np.eye(4))
    with pytest.raises(UsageError, match="calibration"):
        CameraWorld(depth=lambda: frame)
    with pytest.raises(UsageError, match="no ground truth"):
        CameraWorld(source="truth", depth=lambda: frame, calibration=np.eye(4))
    assert main(["run", "--robot", HOST, "--gripper", HOST, "--camera", "realsense", "--policy", "random"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--calibration" in err[0], err

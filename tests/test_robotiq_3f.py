"""The Robotiq 3F asset and `SimGripper`: compiles cleanly, closes monotonically, holds the
paper's cuboids (70–90 mm, 140 kg/m^3) in pinch mode while its mount accelerates, reports the
status registers like the real gripper, and rejects bad requests.

The test rig attaches the gripper with PyMJCF to a site of a mount body that slides along world
x, y, z (stiff position servos, gravity compensated), fingers pointing down (tcp z = -world z,
tcp x = world x). A cuboid rests on a narrow pedestal between the open pads.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import pytest
from dm_control import mjcf

from twin.robot.interface import (
    Gripper,
    GripperMode,
    GripperStatus,
    MotionRejected,
    MotionStatus,
    ObjectDetection,
)
from twin.robot.profiles import trapezoid
from twin.robot.sim_gripper import (
    PINCH_GAP_CLOSED_M,
    PINCH_GAP_OPEN_M,
    PINCH_GAP_TABLE,
    SimGripper,
    pinch_gap_to_position,
)

ASSETS = Path(__file__).resolve().parents[1] / "assets" / "robotiq_3f"
PREFIX = "robotiq_3f/"
TCP_HEIGHT = 0.30  # m, world z of the tcp at the start
DENSITY = 140.0  # kg/m^3, the paper's cuboids
MOUNT_KP = 2.0e4  # N/m, explicit mount servo (moving mass about 2.8 kg)
MOUNT_KD = 300.0  # N s/m


@dataclass
class Rig:
    """Gripper on a 3-slide mount. The mount is driven by an explicit force
    f = M a_ref + kp (x_ref - x) + kd (v_ref - v) in ``qfrc_applied`` rather than by actuator
    damping: with ``implicitfast`` a large actuator kv on the mount makes a held box appear to lag
    by about a_ref * dt per step (up to 3.4 mm at 10 m/s^2), an integrator artefact, not slip."""

    model: mujoco.MjModel
    data: mujoco.MjData
    gripper: SimGripper
    dofs: np.ndarray
    mass: float
    ref: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))  # rows x, v, a (world)

    def step(self, n: int) -> None:
        for _ in range(n):
            self.gripper.update(self.data.time)
            x, v = self.data.qpos[self.dofs], self.data.qvel[self.dofs]
            self.data.qfrc_applied[self.dofs] = (self.mass * self.ref[2] + MOUNT_KP * (self.ref[0] - x)
                                                 + MOUNT_KD * (self.ref[1] - v))
            mujoco.mj_step(self.model, self.data)

    def T_world_tcp(self) -> tuple[np.ndarray, np.ndarray]:
        site = self.data.site(PREFIX + "tcp")
        return site.xpos.copy(), site.xmat.reshape(3, 3).copy()

    def box_in_tcp(self) -> np.ndarray:
        p, R = self.T_world_tcp()
        return R.T @ (self.data.body("box").xpos - p)


def build_rig(box_size: float | None, noslip: int = 0) -> Rig:
    """World with floor, the slide mount (gripper pointing down) and optionally a cuboid of side
    ``box_size`` resting on a narrow pedestal with its centre at the tcp."""
    root = mjcf.RootElement(model="grip_rig")
    root.compiler.angle = "radian"
    root.option.timestep = 0.002
    root.option.integrator = "implicitfast"
    root.option.cone = "elliptic"
    root.option.impratio = 10
    root.option.noslip_iterations = noslip
    root.worldbody.add("geom", name="floor", type="plane", size=[1, 1, 0.01])
    mount = root.worldbody.add("body", name="mount", gravcomp=1)
    for axis, name in zip(np.eye(3), "xyz", strict=True):
        mount.add("joint", name=f"slide_{name}", type="slide", axis=axis)
    mount.add("geom", type="box", size=[0.04, 0.04, 0.01], mass=0.5, contype=0, conaffinity=0)
    site = mount.add("site", name="flange", pos=[0, 0, TCP_HEIGHT + 0.2185], euler=[np.pi, 0, 0])
    site.attach(mjcf.from_path(str(ASSETS / "robotiq_3f.xml")))
    if box_size is not None:
        h = box_size / 2
        root.worldbody.add("geom", name="pedestal", type="box",
                           size=[0.015, 0.015, (TCP_HEIGHT - h) / 2], pos=[0, 0, (TCP_HEIGHT - h) / 2])
        box = root.worldbody.add("body", name="box", pos=[0, 0, TCP_HEIGHT + 0.001])
        box.add("freejoint")
        box.add("geom", type="box", size=[h, h, h], density=DENSITY, friction=[0.6, 0.005, 0.0001])
    model = mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    dofs = np.array([model.jnt_dofadr[model.joint(f"slide_{n}").id] for n in "xyz"])
    mount_id = model.body("mount").id
    holder: list[Rig] = []
    gripper = SimGripper(model, data, PREFIX, lambda n: holder[0].step(n))
    holder.append(Rig(model, data, gripper, dofs, float(model.body_subtreemass[mount_id])))
    return holder[0]


def sampled(distance: float, accel: float, vmax: float, dt: float) -> np.ndarray:
    """The UR trapezoid (`twin.robot.profiles.trapezoid`) sampled every ``dt``: rows s, v, a."""
    prof = trapezoid(distance, vmax, accel)
    t = np.arange(0.0, prof.duration + dt, dt)
    return np.array([[prof.s(x) for x in t], [prof.speed(x) for x in t], [prof.acceleration(x) for x in t]])


def shake(rig: Rig, accel: float, moves: list[tuple[np.ndarray, float]],
          vmax: float = 0.25) -> tuple[float, float]:
    """Drive the mount through ``moves`` (unit direction, distance in m) with trapezoids of
    ``accel``; return (largest box displacement in the tcp frame since the call (m), peak mount
    acceleration (m/s^2))."""
    p0 = rig.box_in_tcp()
    slip, peak = 0.0, 0.0
    for direction, distance in moves:
        start = rig.ref[0].copy()
        for s, v, a in sampled(distance, accel, vmax, rig.model.opt.timestep).T:
            rig.ref = np.stack([start + s * direction, v * direction, a * direction])
            rig.step(1)
            slip = max(slip, float(np.linalg.norm(rig.box_in_tcp() - p0)))
            peak = max(peak, float(np.linalg.norm(rig.data.qacc[rig.dofs])))
        rig.ref[1:] = 0.0
        rig.step(50)
        slip = max(slip, float(np.linalg.norm(rig.box_in_tcp() - p0)))
    return slip, peak


UP, SIDE_X, SIDE_Y = np.array([0, 0, 1.0]), np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
MOVES = [(UP, 0.05), (SIDE_X, 0.04), (-SIDE_X, 0.04), (SIDE_Y, 0.04), (-UP, 0.03)]


def grasp(size: float, force: int = 128, noslip: int = 0) -> tuple[Rig, GripperStatus]:
    """Build the rig with a cuboid, activate, pinch mode, close on it (speed 128)."""
    rig = build_rig(size, noslip)
    rig.step(100)  # the box settles on the pedestal
    assert rig.gripper.activate().ready
    rig.gripper.set_mode("pinch")
    status = rig.gripper.move(255, speed=128, force=force)
    rig.step(100)
    return rig, status


def test_scene_compiles_and_steps_without_warnings() -> None:
    model = mujoco.MjModel.from_xml_path(str(ASSETS / "scene.xml"))
    data = mujoco.MjData(model)
    close = model.actuator(PREFIX + "close").id
    for i in range(500):
        data.ctrl[close] = 255.0 * min(1.0, i / 250)
        mujoco.mj_step(model, data)
    assert data.time == pytest.approx(1.0)
    assert int(data.warning.number.sum()) == 0
    assert np.all(np.isfinite(data.qpos))


def test_implements_interface_and_closes_monotonically() -> None:
    rig = build_rig(None)
    g = rig.gripper
    assert isinstance(g, Gripper)
    assert g.status().init_status == 0
    assert g.activate().ready
    assert g.set_mode(GripperMode.PINCH).mode == GripperMode.PINCH
    pads = [rig.model.geom(PREFIX + f"pad_{f}").id for f in "abc"]
    gaps, positions = [], []
    for request in range(0, 256, 51):
        status = g.move(request, speed=255, force=100)
        assert status.motion == MotionStatus.AT_REQUEST, (request, status)
        positions.append(status.position[0])
        _, R = rig.T_world_tcp()
        x = [R[:, 0] @ rig.data.geom_xpos[p] for p in pads]
        gaps.append(x[0] - max(x[1], x[2]) - 0.006)  # pad centres -> faces (3 mm each)
        table = np.interp(request, [p for p, _ in PINCH_GAP_TABLE], [g for _, g in PINCH_GAP_TABLE])
        assert gaps[-1] == pytest.approx(table, abs=1.5e-3), request
    assert np.all(np.diff(gaps) < -0.01)
    assert np.all(np.diff(positions) > 40)
    assert gaps[0] > 0.09 + 0.02  # 90 mm boxes fit with 10 mm each side
    status = g.status()
    assert status.detection[:3] == (ObjectDetection.AT_REQUEST,) * 3
    assert not status.object_held


def test_gap_table_inverse() -> None:
    assert pinch_gap_to_position(PINCH_GAP_OPEN_M) == 0
    assert pinch_gap_to_position(PINCH_GAP_CLOSED_M) == 255
    assert 70 < pinch_gap_to_position(0.09) < 80
    with pytest.raises(ValueError, match="stroke"):
        pinch_gap_to_position(0.2)


@pytest.mark.parametrize("size", [0.07, 0.08, 0.09])
def test_pinch_holds_cuboid_through_mount_motion(size: float) -> None:
    rig, status = grasp(size)
    assert status.object_held, status
    assert status.detection[:3] == (ObjectDetection.CONTACT_CLOSING,) * 3
    assert status.motion == MotionStatus.ALL_STOPPED_EARLY
    assert abs(status.position[0] - pinch_gap_to_position(size)) < 10
    slip, peak = shake(rig, accel=1.0, moves=MOVES)
    print(f"size {size * 1000:.0f} mm: slip {slip * 1000:.3f} mm, peak mount accel {peak:.2f}")
    assert slip < 2e-3
    assert rig.box_in_tcp()[2] == pytest.approx(0.0, abs=0.01)
    assert rig.gripper.status().object_held


@pytest.mark.slow
@pytest.mark.parametrize("size", [0.07, 0.09])
def test_pinch_holds_at_minimum_force_through_50_m_s2(size: float) -> None:
    rig, status = grasp(size, force=0)
    assert status.object_held
    long_moves = [(UP, 0.10), (SIDE_X, 0.10), (-SIDE_X, 0.10), (SIDE_Y, 0.10), (-UP, 0.08)]
    slip, peak = shake(rig, accel=50.0, moves=long_moves, vmax=3.0)
    print(f"size {size * 1000:.0f} mm, force 0: slip {slip * 1000:.3f} mm, peak {peak:.1f} m/s^2")
    assert peak > 45.0
    assert slip < 2e-3


def test_modes_turn_the_scissor_axis() -> None:
    rig = build_rig(None)
    g = rig.gripper
    g.activate()
    scissor, scissor_c = (rig.model.jnt_qposadr[rig.model.joint(PREFIX + n).id]
                          for n in ("scissor_b", "scissor_c"))
    for mode, angle in (("basic", 0.0), ("wide", -0.178), ("pinch", 0.16)):
        status = g.set_mode(mode)
        assert status.ready and status.mode == GripperMode[mode.upper()]
        assert rig.data.qpos[scissor] == pytest.approx(angle, abs=0.01)
        assert rig.data.qpos[scissor_c] == pytest.approx(angle, abs=0.01)
    g.set_mode("scissor")
    status = g.move(255)
    assert status.motion == MotionStatus.AT_REQUEST
    assert rig.data.qpos[scissor] == pytest.approx(0.192, abs=0.01)
    assert status.position[0] < 5  # the fingers stay open in scissor mode


def test_empty_close_reports_at_request() -> None:
    rig = build_rig(None)
    rig.gripper.activate()
    status = rig.gripper.move(255, speed=255, force=128)
    assert status.motion == MotionStatus.AT_REQUEST
    assert status.detection[:3] == (ObjectDetection.AT_REQUEST,) * 3
    assert not status.object_held
    assert status.position[0] >= 252


def test_bad_arguments_and_faults_are_rejected() -> None:
    rig = build_rig(None)
    g = rig.gripper
    with pytest.raises(MotionRejected, match="activate"):
        g.move(100)
    g.activate()
    with pytest.raises(MotionRejected, match=r"0\.\.255"):
        g.move(300)
    with pytest.raises(MotionRejected, match="allowed"):
        g.set_mode("foo")
    g.inject_fault(0x0E)
    assert g.status().fault == 0x0E
    with pytest.raises(MotionRejected, match="fault"):
        g.move(100)
    assert g.activate().fault == 0
    assert g.move(100, wait=False).motion == MotionStatus.MOVING
    rig.step(500)  # someone else steps the physics: the non-blocking move completes
    assert g.status().motion == MotionStatus.AT_REQUEST

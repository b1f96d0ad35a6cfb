"""The UR5e asset (assets/ur5e) against UR's kinematics, datasheet limits and the servo spec."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
from dm_control import mjcf

from twin.errors import UsageError
from twin.geometry.transforms import T_to_pose, orientation_error
from twin.robot.interface import JOINT_NAMES
from twin.robot.ur_kinematics import (
    JOINT_LOWER,
    JOINT_TORQUE_LIMIT,
    JOINT_UPPER,
    JOINT_VEL_LIMIT,
    UR5E_DH,
    fk_dh,
    fk_dh_frames,
    within_limits,
)
from twin.sim import physics

ASSET_DIR = Path(__file__).resolve().parents[1] / "assets" / "ur5e"
ARM_XML = ASSET_DIR / "ur5e.xml"
SCENE_FILES = [ARM_XML, ASSET_DIR / "scene.xml"]

# UR's DH article: link masses (kg) and centres of mass in the DH link frames (m).
UR_LINK_MASS = [3.761, 8.058, 2.846, 1.37, 1.3, 0.365]
UR_LINK_COM = [
    [0.0, -0.02561, 0.00193],
    [0.2125, 0.0, 0.11336],
    [0.15, 0.0, 0.0265],
    [0.0, -0.0018, 0.01634],
    [0.0, 0.0018, 0.01634],
    [0.0, 0.0, -0.001159],
]
LINK_BODIES = [
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
]
PAYLOAD_KG = 2.0


def _load(path: Path | None = None) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_path(str(path or ARM_XML))
    return model, mujoco.MjData(model)


def _random_reachable_q(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    """Joint vectors in [-pi, pi] whose flange is above z = 0.05 m and whose other DH frames
    are above the table top — poses the real arm could hold over the table."""
    out: list[np.ndarray] = []
    while len(out) < n:
        q = rng.uniform(-np.pi, np.pi, 6)
        frames = fk_dh_frames(q)
        if frames[6][2, 3] > 0.05 and all(frames[i][2, 3] > 0.0 for i in range(2, 6)):
            out.append(q)
    return out


def _arm_with_payload(mass: float) -> mjcf.Physics:
    """dm_control composition: project physics options, the arm attached to an empty world and
    a ``mass`` kg cylinder (not gravity-compensated, COM 60 mm out along tool z) attached at the
    ``flange`` site — a stand-in for the gripper."""
    root = mjcf.RootElement(model="hold_test")
    root.option.set_attributes(
        timestep=physics.TIMESTEP,
        integrator=physics.INTEGRATOR,
        cone=physics.CONE,
        impratio=physics.IMPRATIO,
        gravity=physics.GRAVITY,
    )
    arm = mjcf.from_path(str(ARM_XML))
    root.attach(arm)
    payload = mjcf.RootElement(model="payload")
    body = payload.worldbody.add("body", name="load", pos=[0.0, 0.0, 0.06])
    body.add("geom", type="cylinder", size=[0.06, 0.06], mass=mass, contype=0, conaffinity=0)
    arm.find("site", "flange").attach(payload)
    return mjcf.Physics.from_mjcf_model(root)


def _warnings(data: mujoco.MjData) -> dict[str, int]:
    return {
        mujoco.mjtWarning(i).name: int(data.warning[i].number)
        for i in range(mujoco.mjtWarning.mjNWARNING.value)
        if data.warning[i].number
    }


@pytest.mark.parametrize("path", SCENE_FILES, ids=lambda p: p.name)
def test_scene_files_compile_and_step_without_warnings(path: Path) -> None:
    model, data = _load(path)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    for _ in range(round(1.0 / physics.TIMESTEP)):
        mujoco.mj_step(model, data)
    assert _warnings(data) == {}
    assert np.all(np.isfinite(data.qpos))
    assert np.allclose(data.qpos, model.key("home").qpos, atol=1e-6)


def test_scene_uses_project_physics_options() -> None:
    model, _ = _load(ASSET_DIR / "scene.xml")
    assert model.opt.timestep == physics.TIMESTEP
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert model.opt.impratio == physics.IMPRATIO
    assert np.allclose(model.opt.gravity, physics.GRAVITY)


def test_joints_actuators_and_limits_match_the_datasheet() -> None:
    model, _ = _load()
    names = tuple(model.joint(i).name for i in range(model.njnt))
    assert names == JOINT_NAMES
    assert tuple(model.actuator(i).name for i in range(model.nu)) == JOINT_NAMES
    assert np.allclose(JOINT_UPPER, [2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi])
    assert np.allclose(JOINT_LOWER, -JOINT_UPPER)
    assert np.allclose(JOINT_VEL_LIMIT, np.pi)
    assert np.allclose(model.jnt_range[:, 0], JOINT_LOWER)
    assert np.allclose(model.jnt_range[:, 1], JOINT_UPPER)
    assert np.all(model.jnt_limited)
    assert np.allclose(JOINT_TORQUE_LIMIT, [150, 150, 150, 28, 28, 28])
    for i in range(model.nu):
        limit = [-JOINT_TORQUE_LIMIT[i], JOINT_TORQUE_LIMIT[i]]
        assert model.actuator_trnid[i, 0] == i  # actuator i drives joint i
        assert np.allclose(model.actuator_ctrlrange[i], model.jnt_range[i])
        assert np.allclose(model.actuator_forcerange[i], limit)
        # Gravity compensation goes through the actuators, so the joint clamp bounds the total.
        assert np.allclose(model.jnt_actfrcrange[i], limit)
    assert np.all(model.jnt_actgravcomp)
    assert np.allclose(model.dof_armature, 0.1)


def test_link_inertials_match_ur_dh_article() -> None:
    model, data = _load()
    rng = np.random.default_rng(7)
    for q in rng.uniform(-np.pi, np.pi, size=(20, 6)):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        frames = fk_dh_frames(q)
        for i, body in enumerate(LINK_BODIES):
            b = model.body(body)
            assert b.mass[0] == pytest.approx(UR_LINK_MASS[i])
            assert model.body_gravcomp[b.id] == 1.0
            com_dh = frames[i + 1] @ np.array([*UR_LINK_COM[i], 1.0])
            assert np.allclose(data.xipos[b.id], com_dh[:3], atol=1e-5), body


def test_flange_matches_dh_forward_kinematics() -> None:
    model, data = _load()
    site = model.site("flange").id
    rng = np.random.default_rng(11)
    worst_mm, worst_deg = 0.0, 0.0
    for q in rng.uniform(JOINT_LOWER, JOINT_UPPER, size=(200, 6)):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        T = fk_dh(q)
        worst_mm = max(worst_mm, 1e3 * float(np.linalg.norm(data.site_xpos[site] - T[:3, 3])))
        R_site = data.site_xmat[site].reshape(3, 3)
        worst_deg = max(worst_deg, np.degrees(orientation_error(R_site, T[:3, :3])))
    print(f"flange vs DH over 200 configurations: worst {worst_mm:.2e} mm, {worst_deg:.2e} deg")
    assert worst_mm < 1.0
    assert worst_deg < 0.1


def test_dh_reference_poses() -> None:
    a, d = UR5E_DH.a, UR5E_DH.d
    # Zero pose: arm stretched along -x, wrist offsets along -y; with every theta zero the
    # orientation is Rx(alpha_1 + alpha_4 + alpha_5) = Rx(pi/2): the flange faces -y.
    T0 = fk_dh(np.zeros(6))
    assert np.allclose(T0[:3, 3], [a[1] + a[2], -(d[3] + d[5]), d[0] - d[4]], atol=1e-12)
    assert np.allclose(T0[:3, :3], [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)
    # FACTS.md: MuJoCo Menagerie's home (q = -pi/2, -pi/2, pi/2, -pi/2, -pi/2, 0) puts the
    # flange at (-0.134, 0.492, 0.488) m, rotvec (-pi, 0, 0), agreeing with DH within 1.5 mm.
    q = np.array([-np.pi / 2, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
    pose = T_to_pose(fk_dh(q))
    assert np.linalg.norm(pose[:3] - [-0.134, 0.492, 0.488]) < 1.5e-3
    assert orientation_error(fk_dh(q)[:3, :3], np.diag([1.0, -1.0, -1.0])) < 1e-9


def test_home_keyframe_points_down_and_clears_the_camera_view() -> None:
    model, data = _load()
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    q = data.qpos.copy()
    assert within_limits(q)
    assert np.allclose(data.ctrl, q)
    T = fk_dh(q)
    assert np.linalg.norm(T[:3, 3] - [0.20, 0.35, 0.45]) < 5e-3
    assert np.degrees(np.arccos(-T[2, 2])) < 0.1  # tool z = -world z
    # Rays from the overhead camera (0.5, 0, 1.0) to the top of a 0.4 m wide pile (up to
    # 0.15 m high) must not touch any arm geom (groups 2 and 3; the standalone arm has no floor).
    cam = np.array([0.5, 0.0, 1.0])
    groups = np.array([0, 0, 1, 1, 0, 0], dtype=np.uint8)
    geom_id = np.zeros(1, dtype=np.int32)
    for r in (0.0, 0.1, 0.2):
        for phi in np.linspace(0.0, 2 * np.pi, 24, endpoint=False):
            target = np.array([0.5 + r * np.cos(phi), r * np.sin(phi), 0.15])
            ray = target - cam
            unit = ray / np.linalg.norm(ray)
            dist = mujoco.mj_ray(model, data, cam, unit, groups, 1, -1, geom_id)
            assert dist < 0 or dist > np.linalg.norm(ray), model.geom(int(geom_id[0])).name


def test_gravity_compensation_is_routed_through_the_actuators() -> None:
    model, data = _load()
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    # At rest, qfrc_bias is gravity alone; the actuators (servo + gravcomp) must cancel it while
    # the servo itself applies nothing, and the passive forces carry no gravcomp.
    assert np.linalg.norm(data.qfrc_bias) > 10.0
    assert np.allclose(data.qfrc_actuator, data.qfrc_bias, atol=1e-9)
    assert np.allclose(data.actuator_force, 0.0, atol=1e-9)
    assert np.allclose(data.qfrc_passive, 0.0, atol=1e-9)


def test_servo_torque_saturates_at_the_limits() -> None:
    model, data = _load()
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    data.ctrl[:] = data.qpos + 0.5  # far beyond what the servos can close in one step
    mujoco.mj_step(model, data)
    assert np.allclose(np.abs(data.actuator_force), JOINT_TORQUE_LIMIT)


def test_servos_hold_random_poses_with_a_payload() -> None:
    sim = _arm_with_payload(PAYLOAD_KG)
    model, data = sim.model.ptr, sim.data.ptr
    site = model.site("ur5e/flange").id
    load = model.body("ur5e/payload/").id
    assert model.body_mass[load:].sum() == pytest.approx(PAYLOAD_KG)
    rng = np.random.default_rng(2024)
    errors_mm = []
    for q in _random_reachable_q(rng, 12):
        mujoco.mj_resetData(model, data)
        data.qpos[:] = q
        data.ctrl[:] = q
        mujoco.mj_forward(model, data)
        # The payload frame is the flange frame (site attachment).
        assert np.allclose(data.xpos[load], data.site_xpos[site], atol=1e-12)
        for _ in range(round(1.5 / physics.TIMESTEP)):
            mujoco.mj_step(model, data)
        assert _warnings(data) == {}
        assert np.max(np.abs(data.qvel)) < 1e-3  # settled, not oscillating
        errors_mm.append(1e3 * np.linalg.norm(data.site_xpos[site] - fk_dh(q)[:3, 3]))
    print(f"servo hold, 12 poses, {PAYLOAD_KG} kg: max {max(errors_mm):.2f} mm, median {np.median(errors_mm):.2f} mm")
    assert max(errors_mm) < 1.0, errors_mm
    # The payload does load the servos: without it, the error would be (near) zero.
    assert max(errors_mm) > 0.01


def test_within_limits_and_bad_input() -> None:
    assert within_limits(np.zeros(6))
    assert within_limits(JOINT_UPPER)
    assert not within_limits([0, 0, np.pi + 0.01, 0, 0, 0])
    assert not within_limits([0, 0, 0, 0, 0, -2 * np.pi - 0.01])
    assert not within_limits(JOINT_UPPER, margin=0.01)
    with pytest.raises(UsageError, match="6 joint angles"):
        fk_dh([0.0] * 5)
    with pytest.raises(UsageError, match="finite"):
        within_limits([0, 0, np.inf, 0, 0, 0])
    with pytest.raises(UsageError, match="margin"):
        within_limits(np.zeros(6), margin=-1.0)


def test_the_composed_scene_finds_the_arm_joints_in_the_interface_order() -> None:
    """`Scene` reads the arm's joints off the composed model; they must be the interface's six, in
    its order (q vectors are indexed by that order everywhere)."""
    from twin.sim.scene import Scene

    scene = Scene.build([])
    assert scene.arm_joint_names == JOINT_NAMES
    assert len(set(scene.arm_qadr.tolist())) == 6

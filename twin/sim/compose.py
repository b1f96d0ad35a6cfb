"""Compose the twin's MJCF with PyMJCF: work cell + UR5e + Robotiq 3F at ``flange`` + objects.

The work cell (table, pedestal, bin, camera ``overhead``, lights) is the root model, so its names
carry no prefix. The gripper is attached to the arm's ``flange`` site and the arm to the world at
the origin: the MuJoCo world frame is the UR5e base frame. Attached names are prefixed
``ur5e/`` and ``ur5e/robotiq_3f/``. Objects are free bodies named by their spec, each with one
box geom (or several convex mesh geoms, see ``ObjectSpec.meshes``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
from dm_control import mjcf

from twin.sim import physics
from twin.sim.assets import load_mjcf

ARM_PREFIX = "ur5e/"
GRIPPER_PREFIX = "ur5e/robotiq_3f/"
OBJECT_FRICTION = (0.6, 0.005, 0.0001)  # sliding, torsional, rolling


@dataclass(frozen=True)
class MeshPart:
    """One convex hull of an object: vertices (V, 3) in the object frame, m."""

    name: str
    vertices: np.ndarray


@dataclass(frozen=True)
class ObjectSpec:
    """An object to place: ``size`` full box extents (m; the mesh's box for mesh objects),
    ``pos`` (m, world) and ``quat`` (w, x, y, z) of its initial pose, ``density`` kg/m³ or
    ``mass`` kg (mass wins when given)."""

    name: str
    size: tuple[float, float, float]
    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    density: float = physics.OBJECT_DENSITY
    rgba: tuple[float, float, float, float] = (0.85, 0.85, 0.82, 1.0)
    mass: float | None = None
    meshes: tuple[MeshPart, ...] = field(default_factory=tuple)
    kind: str = "cuboid"


def _set_options(root: mjcf.RootElement, sleep: bool) -> None:
    opt = root.option
    opt.timestep = physics.TIMESTEP
    opt.integrator = physics.INTEGRATOR
    opt.cone = physics.CONE
    opt.impratio = physics.IMPRATIO
    opt.gravity = physics.GRAVITY
    if sleep:
        opt.flag.sleep = "enable"
        opt.sleep_tolerance = physics.SLEEP_TOLERANCE
    root.size.memory = "64M"


def _add_object(root: mjcf.RootElement, spec: ObjectSpec, mocap: bool = False) -> None:
    body = root.worldbody.add("body", name=spec.name, pos=spec.pos, quat=spec.quat, mocap=mocap or None)
    if not mocap:
        body.add("freejoint", name=f"{spec.name}_joint")
    common = dict(friction=OBJECT_FRICTION, condim=4, rgba=spec.rgba)
    if spec.meshes:
        for part in spec.meshes:
            asset = root.asset.add("mesh", name=f"{spec.name}_{part.name}", vertex=part.vertices.ravel())
            body.add("geom", name=f"{spec.name}_{part.name}", type="mesh", mesh=asset, **common,
                     density=spec.density)
    else:
        half = tuple(0.5 * s for s in spec.size)
        body.add("geom", name=f"{spec.name}_geom", type="box", size=half, density=spec.density,
                 **common)
    if spec.mass is not None:
        # Scale the computed inertia to the given mass: set explicit mass via a compiler pass.
        for geom in body.find_all("geom"):
            geom.density = None
            geom.mass = spec.mass / max(len(body.find_all("geom")), 1)


def _make_rigid(model: mjcf.RootElement) -> None:
    """Remove every joint (and what drives it) so the model becomes one rigid body tree; the
    IK model uses a rigid, open gripper as the collision envelope of the tool."""
    for tag in ("actuator", "tendon", "equality", "contact", "sensor"):
        section = getattr(model, tag, None)
        if section is not None:
            for child in list(section.all_children()):
                child.remove()
    for joint in model.find_all("joint"):
        joint.remove()


def compose(objects: list[ObjectSpec], with_robot: bool = True, sleep: bool = False,
            obstacles_only: bool = False) -> mjcf.RootElement:
    """Build the scene's MJCF tree (not yet compiled). With ``obstacles_only`` (the IK model)
    objects are fixed mocap bodies and the gripper is rigid and open."""
    root = load_mjcf("workcell")
    root.model = "clutternav_scene"
    _set_options(root, sleep)
    if with_robot:
        arm = load_mjcf("ur5e")
        gripper = load_mjcf("robotiq_3f")
        for model in (arm, gripper):
            for key in model.find_all("key"):
                key.remove()
        if obstacles_only:
            _make_rigid(gripper)
        arm.find("site", "flange").attach(gripper)
        root.worldbody.attach(arm)
    for spec in objects:
        _add_object(root, spec, mocap=obstacles_only)
    return root


def compile_model(root: mjcf.RootElement) -> mujoco.MjModel:
    """Compile a PyMJCF tree into an `mujoco.MjModel` (assets passed in memory)."""
    return mujoco.MjModel.from_xml_string(root.to_xml_string(), assets=root.get_assets())


def arm_home_qpos() -> np.ndarray:
    """The ``home`` keyframe of ``ur5e.xml`` (6 joint angles, rad)."""
    arm = load_mjcf("ur5e")
    key = arm.find("key", "home")
    if key is None or key.qpos is None:
        raise ValueError("ur5e.xml has no 'home' keyframe with qpos")
    return np.asarray(key.qpos, dtype=float)[:6]

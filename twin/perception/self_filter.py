"""Robot self-filter for perception: drop the points that lie on the arm or the gripper.

The robot's collision primitives (capsules, cylinders, boxes, spheres) are read at their current
world poses and inflated by ``margin``; a point inside any of them belongs to the robot. The same
function serves the real robot, fed with the measured joint angles through a kinematic copy of
the model. Pure numpy on (..., 3) arrays, frames: base = world, metres.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Volume:
    kind: int  # mujoco.mjtGeom value
    pos: FloatArray  # (3,) centre, world
    R: FloatArray  # (3, 3) geom axes as columns
    size: FloatArray  # MuJoCo geom size (half extents / radius, half length)


def robot_volumes(model: mujoco.MjModel, data: mujoco.MjData, prefix: str) -> list[Volume]:
    """Every geom of the bodies whose names start with ``prefix`` (e.g. ``ur5e/``)."""
    out = []
    for g in range(model.ngeom):
        if not model.body(model.geom_bodyid[g]).name.startswith(prefix):
            continue
        kind = int(model.geom_type[g])
        if kind == mujoco.mjtGeom.mjGEOM_MESH or model.geom_rgba[g][3] == 0:
            continue
        out.append(Volume(kind, data.geom_xpos[g].copy(), data.geom_xmat[g].reshape(3, 3).copy(),
                          model.geom_size[g].copy()))
    return out


def inside_any(points: FloatArray, volumes: list[Volume], margin: float = 0.02) -> NDArray[np.bool_]:
    """Mask (...,) of the points within ``margin`` of any volume (NaN points: False)."""
    shape = points.shape[:-1]
    p = points.reshape(-1, 3)
    hit = np.zeros(len(p), bool)
    ok = np.isfinite(p).all(axis=1)
    for v in volumes:
        local = (p[ok] - v.pos) @ v.R  # coordinates in the geom frame
        if v.kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            inside = np.linalg.norm(local, axis=1) < v.size[0] + margin
        elif v.kind in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
            z = np.clip(local[:, 2], -v.size[1], v.size[1])
            radial = np.linalg.norm(local[:, :2], axis=1)
            if v.kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
                inside = np.linalg.norm(local - np.column_stack([0 * z, 0 * z, z]), axis=1) < v.size[0] + margin
            else:
                inside = (radial < v.size[0] + margin) & (np.abs(local[:, 2]) < v.size[1] + margin)
        else:  # boxes (and anything else: its bounding box)
            inside = np.all(np.abs(local) < v.size[:3] + margin, axis=1)
        idx = np.flatnonzero(ok)
        hit[idx[inside]] = True
    return hit.reshape(shape)


class KinematicSelfFilter:
    """The self-filter of an arm known only by its joint angles (the real UR5e): a kinematic copy
    of the twin's arm and gripper (no objects), posed at the measured ``q`` (rad). The base frame
    of the real arm is the twin's world frame, so the volumes come out in the cloud's frame. The
    copy's fingers stay open (the widest the gripper reaches)."""

    def __init__(self, margin: float = 0.02) -> None:
        from twin.sim.scene import Scene

        self.margin = margin
        self._scene = Scene.build([], with_robot=True)

    def volumes(self, q: FloatArray) -> list[Volume]:
        sc = self._scene
        sc.data.qpos[sc.arm_qadr] = np.asarray(q, dtype=np.float64)
        mujoco.mj_kinematics(sc.model, sc.data)
        return robot_volumes(sc.model, sc.data, sc.arm_prefix)

    def exclude(self, q: FloatArray) -> Callable[[FloatArray], NDArray[np.bool_]]:
        """The ``exclude`` mask function `twin.perception.perceive` takes, for the arm at ``q``."""
        vols, margin = self.volumes(q), self.margin
        return lambda pts: inside_any(pts, vols, margin)

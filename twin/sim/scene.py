"""The twin at run time: a compiled scene with named objects, stepping, snapshots and settling.

`Scene` owns one `mujoco.MjModel` / `mujoco.MjData`. Objects are free bodies; their poses are
read from ``data.xpos`` / ``data.xquat`` (world = UR base frame, m, quaternion w-x-y-z).
Controllers (the sim gripper, the arm servo interpolator) register an ``update(t)`` callable that
runs before every physics step, so commands progress whoever steps the physics.

Deleting an object (the paper's removal) parks it far from the cell with collisions and gravity
off, so the model keeps its size and snapshots stay valid.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import mujoco
import numpy as np

from twin import truth
from twin.errors import UsageError
from twin.geometry.box import Box
from twin.sim import physics
from twin.sim.compose import (
    ARM_PREFIX,
    GRIPPER_PREFIX,
    ObjectSpec,
    arm_home_qpos,
    compile_model,
    compose,
)

PARK_Z = -5.0  # m, where deleted objects are parked (below the floor, out of everything)
BIN_INNER_HALF, BIN_HEIGHT = 0.15, 0.15  # m, assets/workcell/workcell.xml
KEEP_AWAKE_TOLERANCE = 1e-5  # sleep tolerance while a removal's aftermath must stay awake


@dataclass(frozen=True)
class Snapshot:
    """Full physics state (mjSTATE_INTEGRATION) plus which objects are removed."""

    state: np.ndarray
    removed: frozenset[str]


class Scene:
    """A compiled twin scene. Build with `Scene.build(objects)`."""

    def __init__(self, model: mujoco.MjModel, objects: list[ObjectSpec], with_robot: bool) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.specs = {o.name: o for o in objects}
        self.object_names: list[str] = [o.name for o in objects]
        self.with_robot = with_robot
        self._body = {n: model.body(n).id for n in self.object_names}
        self._qadr = {n: int(model.jnt_qposadr[model.body_jntadr[b]]) for n, b in self._body.items()}
        self._vadr = {n: int(model.jnt_dofadr[model.body_jntadr[b]]) for n, b in self._body.items()}
        self._geoms = {
            n: [g for g in range(model.ngeom) if model.geom_bodyid[g] == b] for n, b in self._body.items()
        }
        self._contype = model.geom_contype.copy()
        self._conaff = model.geom_conaffinity.copy()
        self._obj_tree = np.array([model.body_treeid[b] for b in self._body.values()], dtype=int)
        self._obj_dofs = np.array([[self._vadr[n] + k for k in range(6)] for n in self.object_names], dtype=int)
        self._obj_dofs = self._obj_dofs.reshape(-1, 6)
        self._present_mask = np.ones(len(self.object_names), bool)
        self.removed: set[str] = set()
        self.controllers: list[Callable[[float], None]] = []
        self._state_size = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_INTEGRATION)
        if with_robot:
            # The arm's joints and actuators in the model's (kinematic) order: shoulder_pan ... wrist_3.
            # (the gripper's joints hang below it as ARM_PREFIX + 'robotiq_3f/...').
            arm_joints = [j for j in range(model.njnt)
                          if model.joint(j).name.startswith(ARM_PREFIX) and model.joint(j).name.count("/") == 1]
            self.arm_joint_names = tuple(model.joint(j).name.removeprefix(ARM_PREFIX) for j in arm_joints)
            self.arm_qadr = model.jnt_qposadr[arm_joints].copy()
            self.arm_dofadr = model.jnt_dofadr[arm_joints].copy()
            self.arm_actuators = np.array([model.actuator(ARM_PREFIX + n).id for n in self.arm_joint_names])
            home = arm_home_qpos()
            self.data.qpos[self.arm_qadr] = home
            self.data.ctrl[self.arm_actuators] = home
        mujoco.mj_forward(model, self.data)

    @classmethod
    def build(cls, objects: list[ObjectSpec], with_robot: bool = True, sleep: bool = False) -> Scene:
        names = [o.name for o in objects]
        if len(set(names)) != len(names):
            raise UsageError("object names must be unique")
        return cls(compile_model(compose(objects, with_robot=with_robot, sleep=sleep)), objects, with_robot)

    # ---- stepping -------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    def step(self, n: int = 1) -> None:
        """Advance physics ``n`` steps, running every controller's ``update(t)`` before each."""
        m, d = self.model, self.data
        if not self.controllers:
            mujoco.mj_step(m, d, n)
            return
        for _ in range(n):
            for update in self.controllers:
                update(d.time)
            mujoco.mj_step(m, d)

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised so far, by name (empty when clean)."""
        out = {}
        for i in range(mujoco.mjtWarning.mjNWARNING):
            count = int(self.data.warning[i].number)
            if count:
                out[mujoco.mjtWarning(i).name] = count
        return out

    # ---- objects --------------------------------------------------------------------------
    @property
    def present(self) -> list[str]:
        """Objects still in the cell, in scene order."""
        return [n for n in self.object_names if n not in self.removed]

    def check_object(self, name: str) -> None:
        if name not in self._body:
            raise UsageError(f"unknown object {name!r}; objects are {self.object_names[0]} .. {self.object_names[-1]}")
        if name in self.removed:
            raise UsageError(f"object {name!r} was already removed")

    def body_id(self, name: str) -> int:
        return self._body[name]

    def geom_ids(self, name: str) -> list[int]:
        return self._geoms[name]

    # Object truth: each accessor raises while ``truth_forbidden`` is set outside a scoring
    # block (`twin.truth`: perception mode never lets the robot side read it).
    truth_forbidden = False

    def pos(self, name: str) -> np.ndarray:
        truth.check(self, "Scene.pos")
        return self.data.xpos[self._body[name]].copy()

    def quat(self, name: str) -> np.ndarray:
        truth.check(self, "Scene.quat")
        return self.data.xquat[self._body[name]].copy()

    def positions(self, names: Iterable[str] | None = None) -> np.ndarray:
        truth.check(self, "Scene.positions")
        names = self.present if names is None else list(names)
        return np.array([self.data.xpos[self._body[n]] for n in names]).reshape(-1, 3)

    def true_boxes(self, names: Iterable[str] | None = None) -> list[Box]:
        """Ground-truth boxes of the given (default: present) objects."""
        truth.check(self, "Scene.true_boxes")
        names = self.present if names is None else list(names)
        return [Box(n, self.pos(n), np.array(self.specs[n].size), self.quat(n)) for n in names]

    def velocities(self, names: Iterable[str] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Linear (m/s) and angular (rad/s) speed of each object."""
        if names is None:
            v = self.data.qvel[self._obj_dofs[self._present_mask]]
        else:
            v = self.data.qvel[self._obj_dofs[[self.object_names.index(n) for n in names]]]
        return np.linalg.norm(v[:, :3], axis=1), np.linalg.norm(v[:, 3:], axis=1)

    def at_rest(self, lin_tol: float = physics.REST_LINEAR, ang_tol: float = physics.REST_ANGULAR,
                names: Iterable[str] | None = None) -> bool:
        if not self.present:
            return True
        lin, ang = self.velocities(names)
        return bool(np.all(lin < lin_tol) and np.all(ang < ang_tol))

    def settle(self, max_time: float = 6.0, min_time: float = 0.3, check_every: int = 25,
               keep_awake_s: float = 0.0) -> tuple[bool, float]:
        """Step until every present object is at rest (checked every ``check_every`` steps after
        ``min_time``) or ``max_time`` of simulated time; returns (settled, seconds simulated).

        With sleeping enabled, ``keep_awake_s`` lowers the sleep tolerance for the first seconds:
        a box that starts to tip from rest accelerates so slowly that MuJoCo would put it back to
        sleep before it moves (measured: a leaning box slept again after 9 steps)."""
        t0 = self.time
        if keep_awake_s > 0 and self.sleep_enabled:
            tol = self.model.opt.sleep_tolerance
            self.model.opt.sleep_tolerance = KEEP_AWAKE_TOLERANCE
            try:
                self.step(max(round(keep_awake_s / self.model.opt.timestep), 1))
            finally:
                self.model.opt.sleep_tolerance = tol
        while True:
            self.step(check_every)
            elapsed = self.time - t0
            done = elapsed >= min_time and self.at_rest()
            if done or elapsed >= max_time:
                mujoco.mj_forward(self.model, self.data)  # poses of the current qpos
                return done, elapsed

    def delete(self, name: str) -> None:
        """Take an object out of the cell (the paper's removal): park it, no contacts, no gravity;
        then wake every object so the pile responds to the lost support (see `wake`)."""
        self.check_object(name)
        self.removed.add(name)
        self._apply_removed()
        self.wake()

    def wake(self, only_asleep: bool = False) -> None:
        """Wake sleeping objects (MuJoCo wakes a tree whose qvel is written non-zero bytewise;
        -0.0 wakes it without changing the physics)."""
        if not self.sleep_enabled:
            return
        trees = self._obj_tree
        mask = self.data.tree_asleep[trees] >= 0 if only_asleep else np.ones(len(trees), bool)
        mask &= self._present_mask
        if mask.any():
            dofs = self._obj_dofs[mask].ravel()
            self.data.qvel[dofs] = np.where(self.data.qvel[dofs] == 0.0, -0.0, self.data.qvel[dofs])

    @property
    def sleep_enabled(self) -> bool:
        return bool(self.model.opt.enableflags & mujoco.mjtEnableBit.mjENBL_SLEEP)

    def _apply_removed(self) -> None:
        m, d = self.model, self.data
        m.geom_contype[:] = self._contype
        m.geom_conaffinity[:] = self._conaff
        m.body_gravcomp[list(self._body.values())] = 0.0
        self._present_mask = np.array([n not in self.removed for n in self.object_names], bool)
        for k, name in enumerate(sorted(self.removed)):
            g = self._geoms[name]
            m.geom_contype[g] = 0
            m.geom_conaffinity[g] = 0
            m.body_gravcomp[self._body[name]] = 1.0
            q = self._qadr[name]
            if d.qpos[q + 2] > PARK_Z + 1.0:
                d.qpos[q: q + 7] = [10.0 + 0.2 * k, 0.0, PARK_Z, 1.0, 0.0, 0.0, 0.0]
                d.qvel[self._vadr[name]: self._vadr[name] + 6] = 0.0
        mujoco.mj_forward(m, d)

    # ---- snapshots ------------------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        state = np.empty(self._state_size)
        mujoco.mj_getState(self.model, self.data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
        return Snapshot(state, frozenset(self.removed))

    def restore(self, snap: Snapshot) -> None:
        """Put the physics back to ``snap``. MuJoCo's sleep countdown is not part of its state
        vector (it would carry over from whatever ran before), so every object is woken: a
        restored state always continues the same way (a settled pile falls asleep again within
        a few steps)."""
        mujoco.mj_setState(self.model, self.data, snap.state, mujoco.mjtState.mjSTATE_INTEGRATION)
        self.removed = set(snap.removed)
        self._apply_removed()
        mujoco.mj_setState(self.model, self.data, snap.state, mujoco.mjtState.mjSTATE_INTEGRATION)
        self.wake()
        mujoco.mj_forward(self.model, self.data)

    # ---- robot ----------------------------------------------------------------------------
    @property
    def gripper_prefix(self) -> str:
        return GRIPPER_PREFIX

    @property
    def arm_prefix(self) -> str:
        return ARM_PREFIX

    def in_bin(self, name: str) -> bool:
        """True when the object's centre lies inside the drop bin (walls, floor to rim)."""
        truth.check(self, "Scene.in_bin")
        b = self.model.body("bin").id
        p = self.data.xpos[self._body[name]] - self.data.xpos[b]
        return bool(abs(p[0]) < BIN_INNER_HALF and abs(p[1]) < BIN_INNER_HALF and 0.0 < p[2] < BIN_HEIGHT + 0.05)

    def table_height(self) -> float:
        return physics.TABLE_TOP_Z

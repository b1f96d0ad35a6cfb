"""`MujocoLogger`: a MuJoCo model's geometry once, then its body poses over ``sim_time``.

Entity layout under ``root`` (default ``world``; the hardware bridge uses ``real`` and ``twin``
in one stream)::

    <root>/<body path>                 Transform3D  body pose in the model's world frame
    <root>/<body path>/<geom name>     Transform3D  (static) geom pose in the body frame
                                       + the shape (static), see `twin.viz.geometry`

``<body path>`` is the body name split at dm_control's ``/`` prefixes (``ur5e/shoulder_link``
-> ``ur5e/shoulder_link``). Body transforms are *world* poses (``data.xpos``, ``data.xquat``),
not parent-relative ones, so no body entity may be an ancestor of another: when one would be
(``ur5e/`` is the attachment body of ``ur5e/shoulder_link``), its geometry moves one level down
to ``<body path>/_body``. The model's world frame is the ``root`` entity's frame (for the twin:
the UR5e base frame).

`MujocoLogger.log_state` sets the ``sim_time`` timeline to ``data.time`` (s) and logs the pose
of every body whose pose changed by more than ``pos_tol`` (m) or ``rot_tol`` (rad) since the
pose last logged for it; a settled pile costs nothing per step. Only bodies with at least one
visible geom are tracked.

Poses are recomputed from ``data.qpos`` / ``data.mocap_*`` with `mujoco.mj_kinematics` on a
private `MjData` (a few µs): after `mujoco.mj_step`, ``data.xpos`` still holds the poses at the
*start* of the step, one timestep behind ``data.time``. The caller's ``data`` is never modified.

Leaving the cell: with ``cell`` (a `twin.viz.framing.Cell`), free bodies (the pile's objects)
are drawn only while their origin lies inside it. Their geometry is then logged on the timeline
(not static) when the body enters the cell, and a flat `rr.Clear` on the body and each of its
geoms removes it when it leaves (a deleted object parked at x = 10 m, z = -5 m), so nothing is
ever drawn far from the cell; a body that comes back (a restored snapshot) is drawn again.
Planes are drawn at most `twin.viz.framing.FLOOR_HALF_EXTENT` from their centre then.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
import rerun as rr
from numpy.typing import NDArray

from twin.errors import UsageError
from twin.viz.framing import FLOOR_HALF_EXTENT, Cell
from twin.viz.geometry import body_entity_paths, entity_part, geom_archetype, normalise_root, quat_xyzw

SIM_TIME = "sim_time"  # timeline name: seconds of simulated time
VISIBLE_GROUPS = (0, 1, 2)  # MuJoCo's viewer shows geom groups 0-2 by default


class MujocoLogger:
    """Logs one `mujoco.MjModel` into ``stream`` under ``root``.

    The static geometry is logged in the constructor. ``groups`` selects which geom groups are
    drawn (MuJoCo's default viewer set; collision geoms of Menagerie models are group 3); geoms
    with alpha 0 are never drawn.
    """

    def __init__(
        self,
        stream: rr.RecordingStream,
        model: mujoco.MjModel,
        root: str = "world",
        *,
        groups: tuple[int, ...] = VISIBLE_GROUPS,
        pos_tol: float = 1e-5,
        rot_tol: float = 1e-4,
        plane_half_extent: float = 2.0,
        cell: Cell | None = None,
    ) -> None:
        if not isinstance(model, mujoco.MjModel):
            raise UsageError(f"MujocoLogger needs a mujoco.MjModel, got {type(model).__name__}")
        if pos_tol < 0 or rot_tol < 0:
            raise UsageError(f"pos_tol and rot_tol must be >= 0, got {pos_tol}, {rot_tol}")
        self.stream = stream
        self.model = model
        self.root = normalise_root(root)
        self.pos_tol = float(pos_tol)
        self.rot_tol = float(rot_tol)
        self.cell = cell
        if cell is not None:
            plane_half_extent = min(plane_half_extent, FLOOR_HALF_EXTENT)

        shapes = {
            g: geom_archetype(model, g, plane_half_extent)
            for g in range(model.ngeom)
            if int(model.geom_group[g]) in groups and model.geom_rgba[g][3] > 0
        }
        shapes = {g: shape for g, shape in shapes.items() if shape is not None}
        self.body_ids: NDArray[np.intp] = np.array(sorted({int(model.geom_bodyid[g]) for g in shapes}), dtype=np.intp)
        self.body_paths = body_entity_paths(model, [int(b) for b in self.body_ids])
        free = [model.body_jntnum[b] > 0 and model.jnt_type[model.body_jntadr[b]] == mujoco.mjtJoint.mjJNT_FREE
                for b in self.body_ids]
        self._leaver = np.array(free, bool) & (cell is not None)  # drawn only inside the cell
        self._shown = ~self._leaver
        leavers = {int(b) for b in self.body_ids[self._leaver]}
        self._geoms: dict[int, list[tuple[str, list[Any]]]] = {int(b): [] for b in self.body_ids}
        self.geom_paths: dict[int, str] = {}
        for g, shape in shapes.items():
            b = int(model.geom_bodyid[g])
            path, parts = self._geom_entity(g, shape)
            self.geom_paths[g] = path
            self._geoms[b].append((path, parts))
            if b not in leavers:
                self.stream.log(path, *parts, static=True)
        self._scratch = mujoco.MjData(model)
        self._last_pos = np.full((len(self.body_ids), 3), np.nan)
        self._last_quat = np.full((len(self.body_ids), 4), np.nan)

    def entity(self, body: str | int) -> str:
        """Full entity path of a body given by name or id (`UsageError` if it is not drawn)."""
        b = body if isinstance(body, int) else mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, body)
        if b not in self.body_paths:
            known = ", ".join(sorted(self.body_paths.values())[:8])
            raise UsageError(f"body {body!r} has no drawn geometry; drawn bodies: {known}, ...")
        return f"{self.root}/{self.body_paths[b]}"

    def _geom_entity(self, g: int, shape: Any) -> tuple[str, list[Any]]:
        model = self.model
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
        part = entity_part(name) if name else f"geom_{g}"
        pose = rr.Transform3D(
            translation=np.asarray(model.geom_pos[g], dtype=np.float32),
            quaternion=rr.Quaternion(xyzw=quat_xyzw(model.geom_quat[g])),
        )
        return f"{self.entity(int(model.geom_bodyid[g]))}/{part}", [pose, shape]

    def _enter_and_leave(self, pos: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Draw the free bodies that entered the cell, clear those that left (module docstring);
        returns which bodies are drawn now."""
        assert self.cell is not None
        inside = self.cell.contains(pos) | ~self._leaver
        for i in np.flatnonzero(self._shown & ~inside):
            b = int(self.body_ids[i])
            for path in [self.entity(b), *(p for p, _ in self._geoms[b])]:
                self.stream.log(path, rr.Clear(recursive=False))
        for i in np.flatnonzero(~self._shown & inside):
            for path, parts in self._geoms[int(self.body_ids[i])]:
                self.stream.log(path, *parts)
        self._shown = inside
        return inside

    def log_state(self, data: mujoco.MjData, *, time_s: float | None = None, force: bool = False) -> int:
        """Set ``sim_time`` to ``time_s`` (default ``data.time``, s) and log the poses of the
        bodies that moved, all of them when ``force``. Returns the number of bodies logged.

        Only ``data.qpos`` and ``data.mocap_*`` are read, so a bridge can log a measured robot by
        writing joint angles into an `MjData` and passing ``time_s``."""
        if not isinstance(data, mujoco.MjData):
            raise UsageError(f"log_state needs a mujoco.MjData, got {type(data).__name__}")
        if data.qpos.shape[0] != self.model.nq or data.xpos.shape[0] != self.model.nbody:
            raise UsageError(
                f"data (nq={data.qpos.shape[0]}, nbody={data.xpos.shape[0]}) does not belong to "
                f"the logged model (nq={self.model.nq}, nbody={self.model.nbody})"
            )
        kin = self._scratch
        kin.qpos[:] = data.qpos
        kin.mocap_pos[:] = data.mocap_pos
        kin.mocap_quat[:] = data.mocap_quat
        mujoco.mj_kinematics(self.model, kin)
        pos = kin.xpos[self.body_ids]
        quat = kin.xquat[self.body_ids]
        # Rotation angle between unit quaternions: 2 acos(|<q1, q2>|) (sign-invariant).
        dot = np.clip(np.abs(np.sum(quat * self._last_quat, axis=1)), 0.0, 1.0)
        moved = (
            force
            | ~np.isfinite(dot)
            | (np.linalg.norm(pos - self._last_pos, axis=1) > self.pos_tol)
            | (2.0 * np.arccos(np.nan_to_num(dot, nan=0.0)) > self.rot_tol)
        )
        self.stream.set_time(SIM_TIME, duration=float(data.time if time_s is None else time_s))
        if self.cell is not None:
            entered = ~self._shown  # (re)appearing bodies: log their pose whatever it was
            moved = (moved | entered) & self._enter_and_leave(pos)
        index = np.flatnonzero(moved)
        if index.size == 0:
            return 0
        pos32, quat32 = pos.astype(np.float32), quat_xyzw(quat)
        for i in index:
            self.stream.log(
                self.entity(int(self.body_ids[i])),
                # from_fields skips the argument juggling of Transform3D(...): ~2x faster.
                rr.Transform3D.from_fields(translation=pos32[i], quaternion=quat32[i]),
            )
        self._last_pos[index] = pos[index]
        self._last_quat[index] = quat[index]
        return int(index.size)

"""MuJoCo geoms as Rerun archetypes, and MuJoCo names as Rerun entity paths.

Every archetype is expressed in the *geom* frame: the shape is centred on the geom origin and
aligned with its axes, exactly as MuJoCo defines ``geom_size`` per type (all lengths in m):

    plane     size[0], size[1] half extents in x, y, drawn at most ``plane_half_extent``
              (0 = infinite: drawn ``plane_half_extent``)
    sphere    size[0] radius
    capsule   size[0] radius, size[1] half length of the cylinder part along z
    ellipsoid size[0:3] semi-axes
    cylinder  size[0] radius, size[1] half length along z
    box       size[0:3] half extents
    mesh      vertices ``mesh_vert`` and triangles ``mesh_face`` (already in the geom frame:
              MuJoCo folds the mesh's own offset into geom_pos / geom_quat when compiling)

The geom frame itself sits at ``geom_pos`` / ``geom_quat`` in its body frame; the caller logs
that as a static `rr.Transform3D` on the geom's entity.

Colour: a geom's ``geom_rgba`` wins unless it is MuJoCo's default (0.5, 0.5, 0.5, 1) and the
geom has a material, in which case ``mat_rgba`` is used (MuJoCo's own rule).
"""

from __future__ import annotations

import re
from collections import Counter
from typing import Any

import mujoco
import numpy as np
import rerun as rr
from numpy.typing import NDArray

from twin.errors import UsageError

_GEOM = mujoco.mjtGeom
_DEFAULT_RGBA = np.array([0.5, 0.5, 0.5, 1.0], dtype=np.float32)
_UNSAFE = re.compile(r"[^A-Za-z0-9_\-]")


def entity_part(name: str) -> str:
    """One entity-path part from a free-form name: characters other than letters, digits,
    ``_`` and ``-`` become ``_`` (so ``/`` no longer splits, ``.`` cannot form ``..``)."""
    return _UNSAFE.sub("_", name) or "_"


def name_parts(name: str) -> list[str]:
    """Entity-path parts of a dm_control-prefixed MuJoCo name: ``"ur5e/shoulder_link"`` ->
    ``["ur5e", "shoulder_link"]``; empty segments (``"ur5e/"``) are dropped."""
    return [entity_part(p) for p in name.split("/") if p]


def normalise_root(root: str) -> str:
    """``"/real/"`` -> ``"real"``; each part sanitised. `UsageError` for an empty root."""
    parts = name_parts(root)
    if not parts:
        raise UsageError(f"logger root must name an entity such as 'world' or 'twin', got {root!r}")
    return "/".join(parts)


def body_entity_paths(model: mujoco.MjModel, body_ids: list[int]) -> dict[int, str]:
    """Entity path (relative to the root) of each body in ``body_ids``, unique, no body path
    an ancestor of another (see the module docstring)."""
    parts: dict[int, list[str]] = {}
    for b in body_ids:
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or ""
        parts[b] = name_parts(name) or [f"body_{b}"]
    prefixes = {tuple(p[:k]) for p in parts.values() for k in range(1, len(p))}
    paths = {b: "/".join([*p, "_body"] if tuple(p) in prefixes else p) for b, p in parts.items()}
    counts = Counter(paths.values())
    return {b: (f"{p}_{b}" if counts[p] > 1 else p) for b, p in paths.items()}


def quat_xyzw(quat_wxyz: NDArray[np.floating[Any]]) -> NDArray[np.float32]:
    """MuJoCo (w, x, y, z) quaternion(s) -> Rerun (x, y, z, w), float32."""
    q = np.asarray(quat_wxyz, dtype=np.float32)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def geom_rgba(model: mujoco.MjModel, geom_id: int) -> NDArray[np.uint8]:
    """The geom's colour as RGBA 0..255 (see the module docstring for the material rule)."""
    rgba = np.asarray(model.geom_rgba[geom_id], dtype=np.float32)
    mat_id = int(model.geom_matid[geom_id])
    if mat_id >= 0 and np.allclose(rgba, _DEFAULT_RGBA):
        rgba = np.asarray(model.mat_rgba[mat_id], dtype=np.float32)
    return np.round(np.clip(rgba, 0.0, 1.0) * 255.0).astype(np.uint8)


def geom_archetype(model: mujoco.MjModel, geom_id: int, plane_half_extent: float = 2.0) -> Any | None:
    """The Rerun archetype drawing geom ``geom_id`` in its own frame, or None for types that
    are not drawn (height fields, SDFs)."""
    kind = int(model.geom_type[geom_id])
    size = np.asarray(model.geom_size[geom_id], dtype=np.float32)
    rgba = geom_rgba(model, geom_id)
    solid = rr.components.FillMode.Solid
    if kind == _GEOM.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], colors=[rgba], fill_mode=solid)
    if kind == _GEOM.mjGEOM_SPHERE:
        return rr.Ellipsoids3D(half_sizes=[size[[0, 0, 0]]], colors=[rgba], fill_mode=solid)
    if kind == _GEOM.mjGEOM_ELLIPSOID:
        return rr.Ellipsoids3D(half_sizes=[size], colors=[rgba], fill_mode=solid)
    if kind == _GEOM.mjGEOM_CAPSULE:
        # Rerun's capsule runs from (0, 0, 0) to (0, 0, length); MuJoCo's is centred.
        return rr.Capsules3D(
            lengths=[2.0 * size[1]],
            radii=[size[0]],
            translations=[[0.0, 0.0, -size[1]]],
            colors=[rgba],
            fill_mode=solid,
        )
    if kind == _GEOM.mjGEOM_CYLINDER:
        return rr.Cylinders3D(lengths=[2.0 * size[1]], radii=[size[0]], colors=[rgba], fill_mode=solid)
    if kind == _GEOM.mjGEOM_PLANE:
        hx = min(float(size[0]), plane_half_extent) if size[0] > 0 else plane_half_extent
        hy = min(float(size[1]), plane_half_extent) if size[1] > 0 else plane_half_extent
        quad = np.array([[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0]], np.float32)
        return rr.Mesh3D(
            vertex_positions=quad,
            triangle_indices=np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32),
            albedo_factor=rgba,
            face_rendering=rr.components.MeshFaceRendering.DoubleSided,
        )
    if kind == _GEOM.mjGEOM_MESH:
        mesh_id = int(model.geom_dataid[geom_id])
        v0, nv = int(model.mesh_vertadr[mesh_id]), int(model.mesh_vertnum[mesh_id])
        f0, nf = int(model.mesh_faceadr[mesh_id]), int(model.mesh_facenum[mesh_id])
        return rr.Mesh3D(
            vertex_positions=np.asarray(model.mesh_vert[v0 : v0 + nv], dtype=np.float32),
            triangle_indices=np.asarray(model.mesh_face[f0 : f0 + nf], dtype=np.uint32),
            albedo_factor=rgba,
        )
    return None

"""`Box`: the one description of an object that perception produces and planning consumes."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass
class Box:
    """An object's estimated box, as the removal skill and the features consume it.

    ``pos``: centre in the base frame (m); ``size``: full extents along the box axes (m);
    ``quat``: orientation (w, x, y, z) of the box axes in the base frame. ``name`` identifies the
    object when known (ground truth); perception uses ``det_k``. ``points`` (optional, (P, 3), m):
    points on the object's surface in the box frame (box centre = origin, box axes) when its shape
    is known — the mesh of a YCB object, a perceived segment; None means "a solid cuboid". Grasp
    planning uses them to find where a non-cuboid is solid (`twin.skill.mesh_grasp`).
    ``normals`` (optional, (P, 3)): the outward unit surface normals at ``points`` (box frame),
    for antipodal contacts; ``com`` (optional, (3,)): the centre of mass in the box frame (the
    box centre when None).
    """

    name: str
    pos: FloatArray
    size: FloatArray
    quat: FloatArray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    points: FloatArray | None = None
    normals: FloatArray | None = None
    com: FloatArray | None = None

    @property
    def yaw(self) -> float:
        """Rotation about base z of the box's x axis (rad), from ``quat``."""
        w, x, y, z = self.quat
        return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))

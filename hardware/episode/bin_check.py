"""Is the released object in the bin? Perceived points inside the bin before and after a removal.

The bin is a box-shaped tray (`BinRegion`: interior centre and half extents in the base frame,
m, and its floor's top z). `points` deprojects a depth frame, keeps what lies over the bin and
drops the robot's own points (the self-filter mask the frame was observed with). A point is *in
the bin* when it lies inside the interior footprint, inset
by ``wall_margin`` from the walls, and at least ``above_floor`` above the floor. The bin's contents
are summarised as a height map (``cell`` m squares, the highest point in each, the floor where
there is none), so objects landing on others count too; a released object is *seen in the bin*
when at least ``min_cells`` cells rose by more than ``rise`` since the observation before the pick. The
check is made only when the bin is in the camera's view (`in_view`: its four interior corners at
floor height project inside the image, in front of the camera); otherwise there is nothing to
say and the pile-region check alone decides (`hardware.episode.world.CameraWorld.confirm_removal`). Pure numpy.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from twin.perception.camera import CameraModel
from twin.perception.deproject import deproject, project

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class BinRegion:
    centre_xy: tuple[float, float]  # m, base frame: the interior's centre
    half_xy: tuple[float, float]  # m: interior half extents along base x and y
    floor_z: float  # m: top of the bin floor
    wall_margin: float = 0.015  # m kept clear of the walls (their tops and edges are not contents)
    above_floor: float = 0.01  # m: lower points are floor
    cell: float = 0.01  # m, height-map resolution
    rise: float = 0.01  # m a cell must rise to count
    min_cells: int = 10  # risen cells that mean "an object arrived" (an 8 cm cube covers ~60)

    @staticmethod
    def from_model(model: object, body: str = "bin", floor: str = "bin_floor") -> BinRegion:
        """The twin's bin (`assets/workcell/workcell.xml`) from a compiled MuJoCo model."""
        b = model.body(body)  # type: ignore[attr-defined]
        g = model.geom(floor)  # type: ignore[attr-defined]
        pos = np.asarray(b.pos, float) + np.asarray(g.pos, float)
        half = np.asarray(g.size, float)
        return BinRegion((float(pos[0]), float(pos[1])), (float(half[0]), float(half[1])), float(pos[2] + half[2]))

    def points(self, depth: NDArray[np.floating], camera: CameraModel,
               exclude: Callable[[FloatArray], NDArray[np.bool_]] | None = None, stride: int = 2) -> FloatArray:
        """The frame's points over the bin (base frame, m): deprojected, cropped to the bin's
        footprint, then the robot's own points dropped (``exclude``) — the crop first, so the
        self-filter sees a few thousand points, not the whole frame."""
        p = deproject(depth, camera, stride=stride).reshape(-1, 3)
        p = p[np.all(np.isfinite(p), axis=1)]
        p = p[np.all(np.abs(p[:, :2] - np.asarray(self.centre_xy)) < np.asarray(self.half_xy), axis=1)]
        return p[~exclude(p)] if exclude is not None and len(p) else p

    def height_map(self, cloud: FloatArray) -> FloatArray:
        """(nx, ny) highest point (m) per cell of the interior; ``floor_z`` where none is."""
        inner = np.asarray(self.half_xy) - self.wall_margin
        n = np.maximum(np.ceil(2 * inner / self.cell).astype(int), 1)
        out = np.full((int(n[0]), int(n[1])), self.floor_z)
        p = np.asarray(cloud, float).reshape(-1, 3)
        rel = p[:, :2] - (np.asarray(self.centre_xy) - inner)
        keep = np.all((rel >= 0) & (rel < 2 * inner), axis=1) & (p[:, 2] > self.floor_z + self.above_floor)
        ij = np.minimum((rel[keep] / self.cell).astype(int), n - 1)
        np.maximum.at(out, (ij[:, 0], ij[:, 1]), p[keep, 2])
        return out

    def in_view(self, camera: CameraModel) -> bool:
        cx, cy = self.centre_xy
        hx, hy = self.half_xy
        corners = np.array([[cx + sx * hx, cy + sy * hy, self.floor_z] for sx in (-1, 1) for sy in (-1, 1)])
        uv, z = project(corners, camera)
        return bool(np.all(z > 0) and np.all((uv[:, 0] >= 0) & (uv[:, 0] <= camera.width - 1)
                                             & (uv[:, 1] >= 0) & (uv[:, 1] <= camera.height - 1)))

    def seen_arriving(self, before: FloatArray, after: FloatArray) -> bool:
        """True when the bin's contents rose over ``min_cells`` cells between the two clouds."""
        rose = self.height_map(after) - self.height_map(before) > self.rise
        return int(np.sum(rose)) >= self.min_cells

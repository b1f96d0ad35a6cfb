"""The work cell as every 3-D view frames it, in the UR5e base frame (= the MuJoCo world), m.

`CELL` is the axis-aligned box that holds everything a recording may draw in 3-D: the table
(top z = -0.30, x -0.30..1.00, y -0.80..0.80), the bin (centre (0.08, -0.60)), the pedestal, the
arm's reach (0.85 m around the base, flange up to ~1 m), the overhead camera (z = 1.0) and the
floor as drawn (half extent `FLOOR_HALF_EXTENT` around the base, z = -1.05). An object outside it
has left the cell (the twin parks deleted objects at x >= 10 m, z = -5 m): loggers clear it
instead of drawing it there (`twin.viz.mujoco_log`).

The eye (`eye_controls`) is an orbital camera at `EYE_POSITION` looking at `LOOK_TARGET`, +z
up: from the front right of the table, about 2.0 m from the look target, so the pile, the arm and the
bin fill the view (the viewer's automatic framing would fit the 6 m floor instead).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import rerun.blueprint as rrb
from numpy.typing import ArrayLike, NDArray

from twin.errors import UsageError

FLOOR_HALF_EXTENT = 1.0  # m: planes are drawn at most this far from their centre
EYE_POSITION = (1.70, 0.95, 0.60)  # m, base frame
LOOK_TARGET = (0.30, -0.20, -0.22)  # m, base frame: between the pile and the bin, on the table
EYE_UP = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class Cell:
    """An axis-aligned box ``lo`` .. ``hi`` (m, base frame)."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]

    def contains(self, points: ArrayLike, margin: float = 0.0) -> NDArray[np.bool_]:
        """(N,) bool: which of the (N, 3) ``points`` (m) lie inside, ``margin`` m of slack."""
        p = np.asarray(points, dtype=np.float64)
        if p.ndim == 1:
            p = p[None]
        if p.ndim != 2 or p.shape[1] != 3:
            raise UsageError(f"points must be (N, 3) positions in m, got shape {p.shape}")
        lo, hi = np.asarray(self.lo) - margin, np.asarray(self.hi) + margin
        return np.all((p >= lo) & (p <= hi), axis=1)  # NaN compares False: outside


CELL = Cell(lo=(-1.05, -1.05, -1.10), hi=(1.20, 1.05, 1.30))


def eye_controls() -> rrb.EyeControls3D:
    """The orbital eye every 3-D view of the project opens with (see the module docstring)."""
    return rrb.EyeControls3D(
        kind=rrb.Eye3DKind.Orbital, position=EYE_POSITION, look_target=LOOK_TARGET, eye_up=EYE_UP
    )


def cell_view(origin: str, name: str, contents: Any = None, overrides: Any = None) -> rrb.Spatial3DView:
    """A `rrb.Spatial3DView` of ``origin`` framed on the work cell (same eye in every view)."""
    kw: dict[str, Any] = {"origin": origin, "name": name, "eye_controls": eye_controls()}
    if contents is not None:
        kw["contents"] = contents
    if overrides:
        kw["overrides"] = overrides
    return rrb.Spatial3DView(**kw)

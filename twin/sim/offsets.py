"""`PhysicsOffsets`: a cell whose physics deliberately differs from the twin's (the "real" cell
of the sim-to-real loop without a robot).

The twin is built from published numbers; a real cell differs in ways nobody measured. These
offsets stand for that, chosen and written down (the defaults are the loop's offset cell,
`docs/dataset.md`):

* sliding friction of every object geom × ``friction`` × u_o (the objects' surfaces: cardboard
  and plastic are slipperier than the twin's 1.0 boxes);
* mass and rotational inertia of every object body × ``mass`` × v_o (the same factor for both,
  so the density changes, not the shape);
* sliding friction of the 3F's three finger pads × ``pad_friction`` (worn or dusty pads: the
  pads have contact priority, so their friction alone sets a pinch's grip);
* the gripper's grip force limit × ``grip_force`` (`twin.robot.sim_gripper.SimGripper.force_scale`:
  a 3F whose current-to-force map is off);

u_o, v_o ~ U(1 − ``jitter``, 1 + ``jitter``) per object, drawn from ``seed`` in the object order
of the scene (`numpy.random.default_rng`): the same seed, the same cell. Two cells are named
(`CELLS`): ``mild``, the defaults (``friction 0.55, mass 1.6, grip_force 0.7, jitter 0.15``,
pads untouched: objects that slip more and press harder on what holds them; it turned out too
mild to fail grasps, 4 of 300 in the loop's collection), and ``harsh`` (``friction 0.5, mass 5.5,
pad_friction 0.3, grip_force 0.25, jitter 0.3``: dense objects, about wood's density, in a weak
pinch of worn pads, so the heavier objects slip or drop, which the twin critic cannot know).
The harsh factors were chosen on validation seeds 6500–6502 (pyramid, clutter, hw_occluded,
the exposure planner, 12 steps): at mass × 4.5 no grasp failed, at × 6 none of the three
episodes reached its target, × 5.5 lies between (one reached, 8 failed attempts).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

import mujoco
import numpy as np

from twin.errors import UsageError


@dataclass(frozen=True)
class PhysicsOffsets:
    """Multipliers on the twin's physics (see the module docstring)."""

    seed: int = 0
    friction: float = 0.55
    mass: float = 1.6
    grip_force: float = 0.7
    jitter: float = 0.15
    pad_friction: float = 1.0

    def __post_init__(self) -> None:
        for name in ("friction", "mass", "grip_force", "pad_friction"):
            v = getattr(self, name)
            if not (np.isfinite(v) and 0.05 <= v <= 20.0):
                raise UsageError(f"physics offset {name} must be a factor in [0.05, 20], got {v!r}")
        if not (np.isfinite(self.jitter) and 0.0 <= self.jitter < 0.9):
            raise UsageError(f"physics offset jitter must be in [0, 0.9), got {self.jitter!r}")

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    def factors(self, n_objects: int) -> tuple[np.ndarray, np.ndarray]:
        """(friction, mass) factor per object, (n,) each: the seeded draws times the offsets."""
        rng = np.random.default_rng([self.seed, 28])
        u = rng.uniform(1.0 - self.jitter, 1.0 + self.jitter, n_objects)
        v = rng.uniform(1.0 - self.jitter, 1.0 + self.jitter, n_objects)
        return self.friction * u, self.mass * v

    def apply(self, scene: Any, gripper: Any | None = None) -> None:
        """Change ``scene``'s model in place (objects' friction, mass, inertia) and ``gripper``'s
        force limit; `mujoco.mj_setConst` recomputes what depends on the masses."""
        m = scene.model
        fric, mass = self.factors(len(scene.object_names))
        for k, name in enumerate(scene.object_names):
            for g in scene.geom_ids(name):
                m.geom_friction[g, 0] *= fric[k]
            b = scene.body_id(name)
            m.body_mass[b] *= mass[k]
            m.body_inertia[b] *= mass[k]
        if self.pad_friction != 1.0:
            prefix = scene.gripper_prefix
            for pad in ("pad_a", "pad_b", "pad_c"):
                m.geom_friction[m.geom(prefix + pad).id, 0] *= self.pad_friction
        mujoco.mj_setConst(m, scene.data)
        if gripper is not None:
            gripper.force_scale = float(self.grip_force)


CELLS: dict[str, PhysicsOffsets] = {
    "mild": PhysicsOffsets(),
    "harsh": PhysicsOffsets(friction=0.5, mass=5.5, grip_force=0.25, jitter=0.3, pad_friction=0.3),
}


def offset_cell(name: str, seed: int) -> PhysicsOffsets:
    """The named cell of `CELLS` with its per-object draws from ``seed``."""
    if name not in CELLS:
        raise UsageError(f"unknown offset cell {name!r}; allowed: {', '.join(CELLS)}")
    return replace(CELLS[name], seed=seed)

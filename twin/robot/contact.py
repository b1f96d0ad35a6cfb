"""The external force on the gripper, from MuJoCo's contacts: what the UR's TCP force estimate
(``actual_TCP_force``) reports on the real arm.

For every active contact between a geom of the tool (the gripper's bodies) and a geom that is
not, `mujoco.mj_contactForce` gives the force in the contact frame (normal first; the frame's
rows are the normal and two tangents, the normal pointing from geom1 to geom2, and the force acts
on geom2 along +normal). Expressed in the world (= base) frame it is ``f_w = frameᵀ f_c``; the
force on the tool is ``+f_w`` when the tool is geom2 and ``−f_w`` when it is geom1:

    F_ext = Σ_contacts ± frameᵀ f_c      (N, base frame; e.g. +z when the fingers press down)

A guarded move stops when the part opposing its direction d̂ (unit), ``−F_ext·d̂``, exceeds the
requested force.
"""

from __future__ import annotations

import mujoco
import numpy as np


def tool_geoms(model: mujoco.MjModel, prefix: str) -> np.ndarray:
    """Boolean mask over geoms: those of bodies whose name starts with ``prefix``."""
    names = [model.body(int(b)).name for b in model.geom_bodyid]
    return np.array([n.startswith(prefix) for n in names], bool)


def external_force(model: mujoco.MjModel, data: mujoco.MjData, tool: np.ndarray) -> np.ndarray:
    """Net contact force (N, base frame) that everything else exerts on the tool geoms."""
    total = np.zeros(3)
    if data.ncon == 0:
        return total
    geoms = data.contact.geom[: data.ncon]
    g1, g2 = tool[geoms[:, 0]], tool[geoms[:, 1]]
    f6 = np.zeros(6)
    for i in np.flatnonzero(g1 ^ g2):
        if data.contact.efc_address[i] < 0:  # excluded / not active
            continue
        mujoco.mj_contactForce(model, data, int(i), f6)
        f_w = data.contact.frame[i].reshape(3, 3).T @ f6[:3]
        total += f_w if g2[i] else -f_w
    return total


def resisting(force: np.ndarray, direction: np.ndarray) -> float:
    """The part of ``force`` opposing the unit ``direction`` of motion (N, ≥ 0 when it resists)."""
    return float(-np.asarray(force) @ np.asarray(direction))

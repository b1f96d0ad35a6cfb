"""The critic's state: per-object features, min-max normalised per scene, padded with a mask.

Paper, Section II.D: for every observed object its position, orientation, vertical offset, L2
distance to the clutter centroid, bounding-box volume and KD-tree neighbour distances. Columns
(`FEATURE_NAMES`), all computed in the base frame (m, m³):

    x, y, z            box centre
    sin4yaw, cos4yaw   yaw about base z encoded as (sin 4ψ, cos 4ψ): a cuboid looks the same
                       after a quarter turn, so ψ and ψ + π/2 give the same row and the encoding
                       never jumps (a raw ψ would wrap at ±π and again at each 90° symmetry)
    bottom             vertical offset of the box's lowest corner above the table (z = table_z)
    d_centroid         ‖p − p̄‖, p̄ the mean centre of the scene's objects
    volume             L·W·H
    nn1, nn2, nn3      distances to the 1st..3rd nearest other object centre (scipy cKDTree);
                       with fewer than k other objects the missing ones repeat the largest
                       distance found (0 for a single object)

That is the ``paper`` feature set (`FEATURE_SETS`). The ``extended`` set appends what holds what
up and the room beside each object (`twin.rl.support.SUPPORT_NAMES`: boxes resting on it, the
load above it, the share of its top covered, what it rests on, its layer in the support graph,
its height above its neighbours, the room for a pinch's fingers) — what tells a pyramid's base
box under two others from a corner box.

Normalisation: each column is mapped to [0, 1] by ``(v − min) / (max − min)`` over the valid
rows of *this* scene; a constant column becomes 0. Rows sit at the given ``slots`` (an object
keeps its slot across removals); empty slots are zero rows with mask False. The result is
deterministic and permutation-equivariant: reordering boxes and slots together gives the same
matrix.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from twin.errors import UsageError
from twin.geometry.box import Box
from twin.rl.support import SUPPORT_NAMES, support_features

N_MAX = 40
K_NEIGHBOURS = 3
FEATURE_NAMES: tuple[str, ...] = (
    "x", "y", "z", "sin4yaw", "cos4yaw", "bottom", "d_centroid", "volume",
    *(f"nn{i + 1}" for i in range(K_NEIGHBOURS)),
)
N_FEATURES = len(FEATURE_NAMES)
FEATURE_SETS: dict[str, tuple[str, ...]] = {"paper": FEATURE_NAMES,
                                            "extended": (*FEATURE_NAMES, *SUPPORT_NAMES)}


def feature_set_of(names: Sequence[str]) -> str | None:
    """The feature set whose columns are ``names`` (a critic's metadata): ``paper`` when empty,
    None for columns of no known set (a critic of some other environment: it reads what it gets)."""
    if not names:
        return "paper"
    for key, cols in FEATURE_SETS.items():
        if tuple(names) == cols:
            return key
    return None


def feature_names(feature_set: str) -> tuple[str, ...]:
    """The columns of a feature set; `UsageError` for an unknown name."""
    if feature_set not in FEATURE_SETS:
        raise UsageError(f"unknown feature set {feature_set!r}; allowed: {', '.join(FEATURE_SETS)}")
    return FEATURE_SETS[feature_set]

F32 = NDArray[np.float32]
FloatArray = NDArray[np.float64]


def _lowest_corner_z(box: Box) -> float:
    w, x, y, z = np.asarray(box.quat, dtype=float) / np.linalg.norm(box.quat)
    row_z = np.array([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])
    return float(box.pos[2] - 0.5 * np.abs(row_z) @ np.asarray(box.size, dtype=float))


def raw_features(boxes: Sequence[Box], table_z: float, feature_set: str = "paper") -> FloatArray:
    """Un-normalised (n, F) feature rows, in the order of ``boxes``."""
    names = feature_names(feature_set)
    n = len(boxes)
    out = np.zeros((n, N_FEATURES))
    if n == 0:
        return np.zeros((0, len(names)))
    pos = np.array([np.asarray(b.pos, dtype=float) for b in boxes]).reshape(n, 3)
    size = np.array([np.asarray(b.size, dtype=float) for b in boxes]).reshape(n, 3)
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(size))):
        raise UsageError("box positions and sizes must be finite numbers")
    yaw = np.array([b.yaw for b in boxes])
    out[:, 0:3] = pos
    out[:, 3] = np.sin(4 * yaw)
    out[:, 4] = np.cos(4 * yaw)
    out[:, 5] = [_lowest_corner_z(b) - table_z for b in boxes]
    centroid = np.array([math.fsum(col) for col in pos.T]) / n  # exact: order-independent
    out[:, 6] = np.linalg.norm(pos - centroid, axis=1)
    out[:, 7] = np.prod(size, axis=1)
    if n > 1:
        k = min(K_NEIGHBOURS + 1, n)
        dist, _ = cKDTree(pos).query(pos, k=k)
        nn = np.asarray(dist, dtype=float).reshape(n, k)[:, 1:]
        fill = np.repeat(nn[:, -1:], K_NEIGHBOURS - nn.shape[1], axis=1)
        out[:, 8:] = np.concatenate([nn, fill], axis=1)
    if feature_set == "extended":
        out = np.concatenate([out, support_features(boxes)], axis=1)
    return out


def normalise(raw: FloatArray) -> FloatArray:
    """Per-column min-max to [0, 1] over the rows; constant columns → 0."""
    if len(raw) == 0:
        return raw.copy()
    lo, hi = raw.min(axis=0), raw.max(axis=0)
    span = hi - lo
    safe = np.where(span > 1e-12, span, 1.0)
    out: FloatArray = np.where(span > 1e-12, (raw - lo) / safe, 0.0)
    return out


def build_state(boxes: Sequence[Box], table_z: float, slots: Sequence[int] | None = None,
                n_max: int = N_MAX, feature_set: str = "paper") -> tuple[F32, NDArray[np.bool_]]:
    """``(features (n_max, F) float32, mask (n_max,) bool)`` for the observed ``boxes``."""
    n_cols = len(feature_names(feature_set))
    n = len(boxes)
    if n > n_max:
        raise UsageError(f"{n} objects do not fit the state of {n_max} rows; allowed: <= {n_max}")
    slot_idx = np.arange(n) if slots is None else np.asarray(list(slots), dtype=int)
    if slot_idx.shape != (n,):
        raise UsageError(f"need one slot per box: {n} boxes, {slot_idx.size} slots")
    if n and (slot_idx.min() < 0 or slot_idx.max() >= n_max or len(set(slot_idx)) != n):
        raise UsageError(f"slots must be distinct integers in 0..{n_max - 1}, got {list(slot_idx)}")
    features = np.zeros((n_max, n_cols), dtype=np.float32)
    mask = np.zeros(n_max, dtype=bool)
    features[slot_idx] = normalise(raw_features(boxes, table_z, feature_set)).astype(np.float32)
    mask[slot_idx] = True
    return features, mask


def observation(features: F32, mask: NDArray[np.bool_]) -> F32:
    """The gym observation: features with the mask appended as a last column, (n_max, F+1)."""
    if features.ndim != 2 or mask.shape != (features.shape[0],):
        raise UsageError(f"features (n, F) and mask (n,) needed, got {features.shape}, "
                         f"{mask.shape}")
    return np.concatenate([features, mask[:, None].astype(np.float32)], axis=1).astype(np.float32)


def split_observation(obs: NDArray[np.floating]) -> tuple[F32, NDArray[np.bool_]]:
    """Inverse of `observation`: (features (n, F), mask (n,))."""
    obs = np.asarray(obs)
    if obs.ndim != 2 or obs.shape[1] < 2:
        raise UsageError(f"observation must be (n, F+1), got shape {obs.shape}")
    return obs[:, :-1].astype(np.float32), obs[:, -1] > 0.5


def state_from_boxes(boxes: Sequence[Box | None], table_z: float, feature_set: str) -> F32:
    """An observation (n_max, F+1) of ``feature_set`` for per-slot ``boxes`` (None: empty slot):
    the same slots, the same mask, the columns of another feature set."""
    slots = [i for i, b in enumerate(boxes) if b is not None]
    feats, mask = build_state([boxes[i] for i in slots], table_z, slots, len(boxes), feature_set)  # type: ignore[misc]
    return observation(feats, mask)


def state_for(state: NDArray[np.floating], boxes: Sequence[Box | None], table_z: float,
              feature_set: str | None) -> NDArray[np.floating]:
    """``state`` when it holds the columns of ``feature_set`` (or the set is unknown), else the
    same slots' observation rebuilt in that set from ``boxes`` (`state_from_boxes`): what a critic
    of another feature set than the observation's reads."""
    if feature_set is None or state.shape[1] == len(feature_names(feature_set)) + 1:
        return state
    return state_from_boxes(boxes, table_z, feature_set)

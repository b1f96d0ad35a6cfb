"""Object identity across observations of a real cell: which detection now is which object before.

Pure functions on arrays. Frames and units: centroids ``pos`` (N, 3) in the robot base frame (m);
``size`` (N, 3) full box extents (m), compared sorted (so a box seen with its axes swapped is the
same box). The assignment minimises the total cost

    c(i, j) = ‖p_i − p'_j‖ + size_weight · ‖sort(s_i) − sort(s'_j)‖  (+ gone_penalty if i is the
    object the robot just removed, which is expected to vanish)

over one-to-one pairs (`scipy.optimize.linear_sum_assignment`); a pair with c > ``gate`` (m) is no
pair. Unpaired old objects *vanished*, unpaired new ones *appeared*; a vanished object that was
not expected to go is flagged, as is every appearance. Identities are stable integers: a track
keeps its id for as long as it is paired, an appearance gets the next free id.

Disturbance per physical object (`disturbance`): each untouched object's centroid displacement
between its two observations; one that vanished unexpectedly counts as moved by ``gate``.
Removal check (`removal_confirmed`): after release the picked object must not be seen in the pile
region (the xy bounds of the pile before the pick, grown by ``margin``) — neither paired with its
old track nor as an appearance there (it fell back onto the pile).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

FloatArray = NDArray[np.float64]
INFEASIBLE = 1e6


@dataclass(frozen=True)
class Tracks:
    """The objects known after an observation: ids (N,), centroids (N, 3) m, sizes (N, 3) m."""

    ids: NDArray[np.int64]
    pos: FloatArray
    size: FloatArray
    next_id: int = 0

    @staticmethod
    def empty() -> Tracks:
        return Tracks(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)), 0)


@dataclass(frozen=True)
class Update:
    """One observation's identities: ``ids[j]`` for detection j, and what changed."""

    tracks: Tracks
    ids: NDArray[np.int64]
    pairs: list[tuple[int, int]] = field(default_factory=list)  # (old id, new detection index)
    vanished: list[int] = field(default_factory=list)  # old ids not seen again
    appeared: list[int] = field(default_factory=list)  # new ids
    unexpected: list[int] = field(default_factory=list)  # vanished ids that were not expected to


def assign(pos0: FloatArray, size0: FloatArray, pos1: FloatArray, size1: FloatArray, gate: float = 0.05,
           size_weight: float = 0.5, penalty: FloatArray | None = None) -> list[tuple[int, int]]:
    """Gated minimum-cost one-to-one pairs (i old, j new); ``penalty`` (N,) m is added to row i."""
    p0, p1 = np.asarray(pos0, float).reshape(-1, 3), np.asarray(pos1, float).reshape(-1, 3)
    if len(p0) == 0 or len(p1) == 0:
        return []
    s0 = np.sort(np.asarray(size0, float).reshape(-1, 3), axis=1)
    s1 = np.sort(np.asarray(size1, float).reshape(-1, 3), axis=1)
    cost = (np.linalg.norm(p0[:, None] - p1[None], axis=2)
            + size_weight * np.linalg.norm(s0[:, None] - s1[None], axis=2))
    if penalty is not None:
        cost = cost + np.asarray(penalty, float)[:, None]
    gated = np.where(cost <= gate, cost, INFEASIBLE)
    rows, cols = linear_sum_assignment(gated)
    return [(int(i), int(j)) for i, j in zip(rows, cols, strict=True) if gated[i, j] < INFEASIBLE]


def update(tracks: Tracks, pos: FloatArray, size: FloatArray, expected_gone: set[int] | None = None,
           gate: float = 0.05, size_weight: float = 0.5, gone_penalty: float = 0.025) -> Update:
    """Pair the detections (``pos``, ``size``) with ``tracks``; ids expected to vanish pay
    ``gone_penalty`` (m) to be paired at all. Same input, same ids (no randomness)."""
    pos = np.asarray(pos, float).reshape(-1, 3)
    size = np.asarray(size, float).reshape(-1, 3)
    gone = expected_gone or set()
    penalty = np.array([gone_penalty if int(i) in gone else 0.0 for i in tracks.ids])
    pairs = assign(tracks.pos, tracks.size, pos, size, gate, size_weight, penalty)
    ids = np.full(len(pos), -1, np.int64)
    for i, j in pairs:
        ids[j] = tracks.ids[i]
    nxt, appeared = tracks.next_id, []
    for j in range(len(pos)):
        if ids[j] < 0:
            ids[j], nxt = nxt, nxt + 1
            appeared.append(int(ids[j]))
    paired = {int(tracks.ids[i]) for i, _ in pairs}
    vanished = [int(i) for i in tracks.ids if int(i) not in paired]
    new = Tracks(ids.copy(), pos.copy(), size.copy(), nxt)
    return Update(new, ids, [(int(tracks.ids[i]), j) for i, j in pairs], vanished, appeared,
                  [i for i in vanished if i not in gone])


def disturbance(before: dict[str, FloatArray], after: dict[str, FloatArray], threshold: float,
                gate: float) -> tuple[float, list[str], list[str]]:
    """(total displacement m, names moved more than ``threshold``, names gone) of the objects in
    ``before`` (the picked one left out by the caller); a gone one counts as moved by ``gate``."""
    total, moved, gone = 0.0, [], []
    for n, p0 in before.items():
        if n in after:
            d = float(np.linalg.norm(np.asarray(after[n]) - np.asarray(p0)))
        else:
            d = gate
            gone.append(n)
        total += d
        if d > threshold:
            moved.append(n)
    return total, moved, gone


def pile_region(pos: FloatArray, margin: float = 0.05) -> FloatArray:
    """The pile's xy bounds grown by ``margin`` (m): [[x0, y0], [x1, y1]]."""
    p = np.asarray(pos, float).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros((2, 2))
    return np.array([p[:, :2].min(axis=0) - margin, p[:, :2].max(axis=0) + margin])


def removal_confirmed(picked_id: int, upd: Update, pos: FloatArray, region: FloatArray) -> bool:
    """True when the picked object is not seen in ``region`` after release: not paired with its
    old track, and no appearance whose centroid lies in the region."""
    if picked_id in upd.ids.tolist():
        j = int(upd.ids.tolist().index(picked_id))
        if _inside(np.asarray(pos, float).reshape(-1, 3)[j], region):
            return False
    p = np.asarray(pos, float).reshape(-1, 3)
    return not any(_inside(p[upd.ids.tolist().index(a)], region) for a in upd.appeared)


def _inside(p: FloatArray, region: FloatArray) -> bool:
    return bool(np.all(p[:2] >= region[0]) and np.all(p[:2] <= region[1]))

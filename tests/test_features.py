"""The critic's feature state: shapes, mask, range, slots, equivariance, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from twin.errors import UsageError
from twin.geometry.box import Box
from twin.rl.features import (
    FEATURE_NAMES,
    N_FEATURES,
    N_MAX,
    build_state,
    observation,
    raw_features,
    split_observation,
)

TABLE_Z = -0.30


def yaw_quat(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def random_boxes(n: int, seed: int = 0) -> list[Box]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        size = rng.uniform(0.07, 0.09, 3)
        pos = np.array([0.5, 0.0, TABLE_Z]) + np.array([*rng.uniform(-0.2, 0.2, 2), size[2] / 2])
        pos[2] += 0.08 * rng.integers(0, 3)
        out.append(Box(f"box_{i:02d}", pos, size, yaw_quat(rng.uniform(-np.pi, np.pi))))
    return out


def test_shapes_mask_and_range():
    boxes = random_boxes(25)
    feats, mask = build_state(boxes, TABLE_Z)
    assert feats.shape == (N_MAX, N_FEATURES) and feats.dtype == np.float32
    assert N_FEATURES == len(FEATURE_NAMES) == 11
    assert mask.dtype == bool and mask[:25].all() and not mask[25:].any()
    assert feats.min() >= 0.0 and feats.max() <= 1.0
    assert np.all(feats[~mask] == 0.0)
    # Every non-constant column spans the full [0, 1] over the valid rows.
    np.testing.assert_allclose(feats[mask].min(axis=0), 0.0)
    np.testing.assert_allclose(feats[mask].max(axis=0), 1.0)


def test_raw_values_mean_what_they_say():
    a = Box("a", np.array([0.5, 0.0, TABLE_Z + 0.04]), np.array([0.08, 0.08, 0.08]))
    b = Box("b", np.array([0.6, 0.0, TABLE_Z + 0.12]), np.array([0.07, 0.08, 0.08]),
            yaw_quat(np.pi / 2 + 0.1))
    c = Box("c", np.array([0.5, 0.3, TABLE_Z + 0.04]), np.array([0.08, 0.08, 0.08]),
            yaw_quat(0.1))
    raw = raw_features([a, b, c], TABLE_Z)
    col = {n: i for i, n in enumerate(FEATURE_NAMES)}
    np.testing.assert_allclose(raw[:, col["bottom"]], [0.0, 0.08, 0.0], atol=1e-12)
    np.testing.assert_allclose(raw[1, col["volume"]], 0.07 * 0.08 * 0.08)
    # The quarter-turn symmetry of a cuboid: yaw pi/2 + 0.1 encodes like yaw 0.1.
    np.testing.assert_allclose(raw[1, [col["sin4yaw"], col["cos4yaw"]]],
                               raw[2, [col["sin4yaw"], col["cos4yaw"]]], atol=1e-12)
    np.testing.assert_allclose(raw[0, col["nn1"]], np.hypot(0.1, 0.08))
    np.testing.assert_allclose(raw[0, col["nn2"]], 0.3)
    # Only two other objects: the missing third neighbour repeats the farthest one.
    np.testing.assert_allclose(raw[:, col["nn3"]], raw[:, col["nn2"]])
    centroid = np.mean([a.pos, b.pos, c.pos], axis=0)
    np.testing.assert_allclose(raw[2, col["d_centroid"]], np.linalg.norm(c.pos - centroid))


def test_a_small_tilt_does_not_flip_the_bottom_offset():
    tilt = 0.2
    quat = np.array([np.cos(tilt / 2), np.sin(tilt / 2), 0.0, 0.0])  # about x
    box = Box("t", np.array([0.5, 0.0, TABLE_Z + 0.06]), np.array([0.08, 0.08, 0.08]), quat)
    raw = raw_features([box], TABLE_Z)
    expected = 0.06 - 0.04 * (np.cos(tilt) + np.sin(tilt))
    assert raw[0, FEATURE_NAMES.index("bottom")] == pytest.approx(expected)


def test_permutation_equivariant_and_deterministic():
    boxes = random_boxes(30, seed=1)
    slots = list(np.random.default_rng(2).permutation(N_MAX)[:30])
    f1, m1 = build_state(boxes, TABLE_Z, slots)
    f2, _ = build_state(boxes, TABLE_Z, slots)
    np.testing.assert_array_equal(f1, f2)
    perm = np.random.default_rng(3).permutation(30)
    f3, m3 = build_state([boxes[i] for i in perm], TABLE_Z, [slots[i] for i in perm])
    np.testing.assert_array_equal(f1, f3)
    np.testing.assert_array_equal(m1, m3)


def test_slots_keep_rows_across_removals():
    boxes = random_boxes(6)
    feats, mask = build_state(boxes[:2] + boxes[3:], TABLE_Z, slots=[0, 1, 3, 4, 5])
    assert mask.tolist()[:6] == [True, True, False, True, True, True]
    assert np.all(feats[2] == 0)
    assert not np.all(feats[3] == 0)


def test_edge_cases_and_errors():
    feats, mask = build_state([], TABLE_Z)
    assert feats.shape == (N_MAX, N_FEATURES) and not mask.any() and not feats.any()
    feats, mask = build_state(random_boxes(1), TABLE_Z)
    assert mask.sum() == 1 and np.all(feats == 0)  # one object: every column is constant
    with pytest.raises(UsageError, match="do not fit"):
        build_state(random_boxes(41), TABLE_Z)
    with pytest.raises(UsageError, match="distinct"):
        build_state(random_boxes(2), TABLE_Z, slots=[1, 1])
    with pytest.raises(UsageError, match="distinct"):
        build_state(random_boxes(2), TABLE_Z, slots=[0, 40])
    with pytest.raises(UsageError, match="one slot per box"):
        build_state(random_boxes(2), TABLE_Z, slots=[0])
    bad = random_boxes(2)
    bad[0].pos = np.array([np.nan, 0.0, 0.0])
    with pytest.raises(UsageError, match="finite"):
        build_state(bad, TABLE_Z)


def test_observation_round_trip():
    feats, mask = build_state(random_boxes(12), TABLE_Z, n_max=20)
    obs = observation(feats, mask)
    assert obs.shape == (20, N_FEATURES + 1) and obs.dtype == np.float32
    np.testing.assert_array_equal(obs[:, -1], mask.astype(np.float32))
    f2, m2 = split_observation(obs)
    np.testing.assert_array_equal(f2, feats)
    np.testing.assert_array_equal(m2, mask)
    with pytest.raises(UsageError):
        observation(feats, mask[:5])

"""Grasp success per object kind: episodes split their attempts by kind, the report tabulates them."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from policies.evaluation import EvalConfig, aggregate, run_all
from policies.report import markdown
from twin.rl.episode import object_kind
from twin.sim import ycb

SHARED = Path(os.environ.get(ycb.ENV_DIR) or Path(__file__).resolve().parents[1] / "../shared/ycb").resolve()


def test_object_kind_is_the_name_without_its_index():
    assert object_kind("box_07") == "box"
    assert object_kind("mustard_bottle_03") == "mustard_bottle"
    assert object_kind("foam_brick_112") == "foam_brick"
    assert object_kind("hammer") == "hammer"  # no index: its own kind
    assert object_kind("box_07_b") == "box_07_b"  # only a trailing index is dropped
    assert object_kind("") == object_kind(None) == "unknown"  # no object linked to the removal


def _check_tallies(records: list[dict]) -> None:
    for r in records:
        assert not r["error"], r["error"]
        tally = r["by_kind"]
        assert sum(t["attempts"] for t in tally.values()) == r["attempts"]
        assert sum(t["removed"] for t in tally.values()) == r["removals"]
        assert all(0 <= t["removed"] <= t["attempts"] for t in tally.values())


def test_cuboid_episodes_count_every_attempt_under_box():
    cfg = EvalConfig(("stack",), ("random",), trials=2, mode="delete", seed0=11, feasibility=False)
    records = run_all(cfg, 1, progress=False)
    _check_tallies(records)
    assert all(set(r["by_kind"]) == {"box"} for r in records)
    (row,) = aggregate(records, cfg)
    assert row["by_kind"] == {"box": {"attempts": sum(r["attempts"] for r in records),
                                      "removed": sum(r["removals"] for r in records)}}
    assert row["by_kind_trials"] == 2
    page = markdown([row], cfg, "cmd", 0, records)
    assert "## Grasp success per object kind" in page and "| stack | Random | 100% of" in page


def test_records_made_before_the_split_have_no_per_kind_table():
    cfg = EvalConfig(("stack",), ("random",), trials=1, mode="delete", seed0=11, feasibility=False)
    records = run_all(cfg, 1, progress=False)
    for r in records:
        del r["by_kind"]  # as in a trial log written before by_kind existed
    (row,) = aggregate(records, cfg)
    assert row["by_kind"] == {} and row["by_kind_trials"] == 0
    assert "per object kind" not in markdown([row], cfg, "cmd", 0, records)


@pytest.mark.skipif(not (SHARED / "YcbHammer").is_dir(), reason=f"YCB test data not found at {SHARED}")
def test_a_mixed_pile_splits_cuboids_from_ycb_objects():
    """Random deletions from a 12-object mixed pile until the hammer is out: each attempt is
    counted under the kind the scene built the object as (a cuboid is a ``box``)."""
    from collections import Counter

    import numpy as np

    from twin.rl.env import RemovalEnv
    from twin.rl.episode import run_episode

    env = RemovalEnv(mode="delete", scenario_options={"ycb_dir": str(SHARED)})

    def first_valid(obs, feasible, rng: np.random.Generator) -> int:  # not the target while others remain
        slots = [int(s) for s in np.flatnonzero(feasible) if s != obs.target_slot]
        return slots[0] if slots else int(obs.target_slot)

    res = run_episode(env, first_valid, "first", "mixed", 3, objects=12, target="hammer", feasibility=False)
    specs = env.world.scene.specs
    built = Counter("box" if specs[s.object].kind == "cuboid" else specs[s.object].kind for s in res.steps)
    assert res.success and res.attempts == 12  # every object went, the hammer last
    assert {k: t["attempts"] for k, t in res.by_kind.items()} == dict(built)
    assert set(built) > {"box"}  # cuboids and YCB objects both
    assert all(t["removed"] == t["attempts"] for t in res.by_kind.values())  # deletion never fails

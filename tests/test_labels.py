"""Dense labels: the label removal against the full one, exact restores, determinism, the store
(hashes, versions, feature sets), resuming without duplicates or gaps."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from twin.errors import DataError, UsageError
from twin.rl.env import RemovalEnv
from twin.rl.features import FEATURE_SETS
from twin.rl.label_store import check_manifest, done_keys, read_labels
from twin.rl.labels import SLOT_FIELDS, Labeller, LabelTask
from twin.skill.label_removal import label_removal

SMALL = Path(__file__).parent / "data" / "labels_small"


@pytest.fixture(scope="module")
def env() -> RemovalEnv:
    return RemovalEnv(mode="physical", features="extended")


def _first(obs: object, mask: np.ndarray, rng: np.random.Generator) -> int:
    return int(np.flatnonzero(mask)[0])


@pytest.mark.parametrize("scenario, seed", [("hw_surface", 1), ("covered", 3)])
def test_label_removal_agrees_with_the_full_removal(env: RemovalEnv, scenario: str, seed: int) -> None:
    from twin.rl.episode import feasible_slots

    env.reset(seed=0, options={"scenario": scenario, "scenario_seed": seed})
    obs, snap = env.last, env.snapshot()
    assert obs is not None
    slots = np.flatnonzero(feasible_slots(obs))
    assert len(slots) >= 2
    for slot in slots:
        full = env.remove_slot(int(slot))
        env.restore(snap)
        lab = label_removal(env.scenario.scene, env.rig.arm, env.rig.gripper, obs.names[slot])  # type: ignore[union-attr]
        env.restore(snap)
        assert lab.success == full.success and lab.moved == full.moved, (obs.names[slot], lab, full)
        assert abs(lab.disturbance_m - full.disturbance_m) <= max(0.002, 0.2 * full.disturbance_m)
        assert lab.sim_time_s < 0.5 * full.sim_time_s  # what makes it a cheap label


def test_labelling_a_state_restores_it_exactly(env: RemovalEnv) -> None:
    env.reset(seed=0, options={"scenario": "covered", "scenario_seed": 7})
    scene = env.scenario.scene  # type: ignore[union-attr]
    qpos, qvel, t = scene.data.qpos.copy(), scene.data.qvel.copy(), scene.time
    lab = Labeller(env)
    rec, ends = lab.label_state()
    assert rec["labelled"].sum() == 2 and len(ends) == 2  # the box on the target and the free one
    np.testing.assert_array_equal(scene.data.qpos, qpos)
    np.testing.assert_array_equal(scene.data.qvel, qvel)
    assert scene.time == t and not scene.removed
    # the box on the target uncovers it, the free box does not
    on_top = rec["target_occlusion"] - rec["target_occlusion_after"]
    names = env.last.names  # type: ignore[union-attr]
    assert on_top[names.index("box_01")] >= 1 and on_top[names.index("box_02")] == 0


def test_a_label_task_is_deterministic(env: RemovalEnv) -> None:
    task = LabelTask("covered", "first", 0, 11, 2)
    a = Labeller(env).label_task(task, _first)
    b = Labeller(env).label_task(task, _first)
    assert set(a) == set(b)
    for k in a:
        if k != "wall_time":
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert a["labelled"].sum() >= 3 and set(SLOT_FIELDS) <= set(a)


def test_the_committed_labels_read_back_checked() -> None:
    m = check_manifest(SMALL)
    ls = read_labels([SMALL], "extended")
    assert m["config"]["scenarios"] == ["covered"] and len(ls.files) == 16
    assert ls.obs.shape[1:] == (40, len(FEATURE_SETS["extended"]) + 1)
    assert ls.labelled.sum() > 40 and np.all(ls.labelled <= ls.graspable)
    assert np.all(ls.reward[~ls.labelled] == 0) and np.all(ls.reward[ls.labelled] <= 0.0 + 1e-9)
    assert read_labels([SMALL], "paper").obs.shape[2] == len(FEATURE_SETS["paper"]) + 1


def _copy(tmp_path: Path) -> Path:
    dst = tmp_path / "labels"
    shutil.copytree(SMALL, dst)
    return dst


def test_doctored_truncated_or_foreign_labels_are_refused(tmp_path: Path) -> None:
    root = _copy(tmp_path)
    shard = sorted((root / "shards").glob("*.npz"))[0]
    data = bytearray(shard.read_bytes())
    data[len(data) // 2] ^= 0xFF
    shard.write_bytes(bytes(data))
    with pytest.raises(UsageError, match="SHA-256"):
        read_labels([root], "extended")
    shard.write_bytes(bytes(data[: len(data) // 3]))
    with pytest.raises(UsageError, match="SHA-256"):
        read_labels([root], "extended")
    root = _copy(tmp_path / "b")
    man = json.loads((root / "manifest.json").read_text())
    man["feature_sets"]["extended"] = man["feature_sets"]["extended"][:-1]
    (root / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(UsageError, match="another feature set"):
        read_labels([root], "extended")
    man["label_version"] = 0
    (root / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(DataError, match="field 'label_version' is '0': this code reads label version"):
        read_labels([root], "paper")
    with pytest.raises(UsageError, match="does not exist"):
        read_labels([tmp_path / "nowhere"], "paper")
    empty = tmp_path / "c"
    shutil.copytree(SMALL, empty)
    shutil.rmtree(empty / "shards")
    with pytest.raises(UsageError, match="no shards"):
        read_labels([empty], "paper")
    with pytest.raises(UsageError, match="unknown feature set"):
        read_labels([SMALL], "colour")


def test_an_interrupted_run_resumes_without_duplicates_or_gaps(tmp_path: Path) -> None:
    from policies.label_job import LabelConfig, run_labels, tasks

    root = tmp_path / "labels"
    config = LabelConfig(("covered",), 4, 2, behaviours=("random", "geometric"), seed0=100)
    keys = {t.key for t in tasks(config)}
    stats = run_labels(config, root, progress=False)  # made by this code (the labels follow the physics)
    assert stats["written"] == len(keys) and done_keys(root) == keys
    victim = sorted((root / "shards").glob("*.json"))[2]
    with np.load(victim.with_suffix(".npz")) as z:
        before = {k: z[k] for k in z.files}
    victim.unlink()  # interrupted between the arrays and their sidecar
    stats = run_labels(config, root, progress=False)
    assert stats["written"] == 1 and stats["resumed"] == len(keys) - 1
    assert done_keys(root) == keys and len(list((root / "shards").glob("*.npz"))) == len(keys)
    with np.load(victim.with_suffix(".npz")) as z:  # the same labels again (same seeds)
        for k in before:
            if k != "wall_time":
                np.testing.assert_array_equal(z[k], before[k], err_msg=k)
    with pytest.raises(UsageError, match="another configuration"):
        run_labels(LabelConfig(("covered",), 3, 1), root, progress=False)


def test_goal_features_see_the_box_on_the_target(env: RemovalEnv) -> None:
    from twin.rl.goal import GOAL_NAMES, goal_features

    env.reset(seed=0, options={"scenario": "covered", "scenario_seed": 21})
    obs = env.last
    assert obs is not None and obs.target_slot is not None
    g = goal_features(obs.boxes, obs.target_slot)
    col = {n: i for i, n in enumerate(GOAL_NAMES)}
    on, free, t = obs.names.index("box_01"), obs.names.index("box_02"), obs.target_slot
    assert g[t, col["is_target"]] == 1 and g[on, col["is_target"]] == 0
    assert g[on, col["covers"]] == 1 and g[on, col["blocks"]] == 1 and g[on, col["overlap"]] > 0.5
    assert g[free, col["covers"]] == 0 and g[free, col["blocks"]] == 0 and g[free, col["near"]] < g[on, col["near"]]
    assert np.all(g[~obs.valid] == 0) and np.all((g >= 0) & (g <= 1))
    perm = [free, on, t]  # the same objects in other slots: the same rows
    g2 = goal_features([obs.boxes[i] for i in perm], 2)
    np.testing.assert_array_equal(g2, g[perm])


def test_the_lookahead_takes_the_box_off_the_target(env: RemovalEnv) -> None:
    from policies.lookahead import LookaheadParams, LookaheadPolicy
    from twin.rl.episode import feasible_slots

    env.reset(seed=0, options={"scenario": "covered", "scenario_seed": 22})
    obs = env.last
    assert obs is not None
    scene = env.scenario.scene  # type: ignore[union-attr]
    qpos = scene.data.qpos.copy()
    policy = LookaheadPolicy(env, LookaheadParams(depth=1, width=3, budget=3))
    choice = policy(obs, feasible_slots(obs), np.random.default_rng(0))
    assert obs.names[choice] == "box_01" and policy.last["tried"] == 2
    np.testing.assert_array_equal(scene.data.qpos, qpos)  # searched on snapshots, restored
    with pytest.raises(UsageError, match=">= 1"):
        LookaheadParams(budget=0)


def test_the_target_term_is_measured_against_the_labels() -> None:
    import torch

    from policies.label_train import TrainConfig, train
    from policies.target_term import contested, hit_rates

    torch.manual_seed(0)
    ls = read_labels([SMALL], "extended")
    assert contested(ls).sum() >= 5  # the box on the target uncovers it, the free box does not
    model, _, _ = train(ls, TrainConfig(arch="set", epochs=15, batch=16, seed=0, val_share=0.2,
                                        set_config={"d_model": 16, "heads": 2, "layers": 1, "ff": 32,
                                                    "goal_dim": 9}))
    rates = hit_rates(ls, model)["all"]
    assert rates["geometric"] == 1.0 and 0.0 < rates["chance"] < 1.0  # the heuristic sees the cover
    assert rates["exposure"] == 1.0 > rates["chance"]

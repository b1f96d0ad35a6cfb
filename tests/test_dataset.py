"""Episodes as a LeRobot v3 dataset (`twin.dataset`), the critic fine-tuned on logged removals
(`policies.dataset_train`) and the offset cell (`twin.sim.offsets`).

One physical twin episode (hw_surface seed 1, the geometric policy: one removal, ~12 s of robot
time) is captured once for the module; everything else reads it or the committed dataset
``tests/data/dataset_offset`` (episodes of the offset cell, `scripts/sim_to_real.py`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data" / "dataset_offset"


@pytest.fixture(scope="module")
def captured(tmp_path_factory: pytest.TempPathFactory):
    from policies.registry import make_policy
    from twin.dataset.capture import EpisodeCapture
    from twin.dataset.writer import write_dataset
    from twin.rl.env import RemovalEnv
    from twin.rl.episode import run_episode

    env = RemovalEnv(mode="physical", source="truth")
    cap = EpisodeCapture("twin", meta={"policy": "geometric"})
    policy = make_policy("geometric", None, env)
    res = run_episode(env, policy, "geometric", "hw_surface", 1, max_steps=2, seed=1, on_start=cap.on_start,
                      before_step=cap.before_step, on_step=cap.on_step)
    ep = cap.finish(env, res)
    env.close()
    out = tmp_path_factory.mktemp("ds") / "one"
    summary = write_dataset([ep], out)
    return ep, res, out, summary


def test_export_and_load_back_give_the_same_frames_actions_and_outcomes(captured, tmp_path):
    """Written, exported (two runs into one) and read back: the frames, actions and outcomes of
    the source episode; the layout is LeRobot v3's."""
    from twin.cli import main
    from twin.dataset.reader import open_dataset, read_episodes

    ep, res, path, summary = captured
    assert summary["episodes"] == 1 and summary["frames"] == len(ep.frames) >= 20  # 12 s of robot time at 2 fps
    info = json.loads((path / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["total_frames"] == len(ep.frames)
    for rel in ("data/chunk-000/file-000.parquet", "meta/episodes/chunk-000/file-000.parquet", "meta/tasks.parquet",
                "meta/stats.json", "videos/observation.images.overhead/chunk-000/file-000.mp4"):
        assert (path / rel).is_file(), rel
    out = tmp_path / "merged"
    assert main(["dataset", "export", str(path), str(path), "--out", str(out)]) == 0
    back = read_episodes(open_dataset(out))
    assert len(back) == 2 and [e.meta["episode_index"] for e in back] == [0, 1]
    for got in back:
        f, g = ep.frames, got.frames
        for key in ("state", "action", "gripper", "depth_mm", "sim_time"):
            np.testing.assert_array_equal(getattr(g, key), getattr(f, key), err_msg=key)
        err = np.abs(g.rgb.astype(int) - f.rgb.astype(int))
        # H.264 yuv420p is lossy, its chroma at 24 × 32: measured mean 4.6, 95th percentile 17 (of 255)
        assert err.mean() < 6.0 and np.percentile(err, 95) < 24, (err.mean(), np.percentile(err, 95))
        assert len(got.removals) == len(ep.removals) == res.attempts
        for a, b, step in zip(got.removals, ep.removals, res.steps, strict=True):
            assert (a.object, a.slot, a.success, a.reason, a.moved, a.disturbance_m, a.moved_far, a.source) == (
                step.object, step.slot, step.outcome["success"], step.outcome["outcome"], step.outcome["moved"],
                step.outcome["disturbance_m"], step.outcome["moved_far"], "twin")
            for fs in ("paper", "extended"):
                np.testing.assert_array_equal(a.features[fs], b.features[fs])
        assert got.meta["record"]["removals"] == res.removals and got.meta["record"]["success"] == res.success
    # the action is what was commanded: it leads the measured joints while the arm moves
    moving = np.abs(np.diff(ep.frames.state[:, :6], axis=0)).max(1) > 1e-3
    assert moving.any() and not np.allclose(ep.frames.action[:, :6], ep.frames.state[:, :6], atol=1e-4)


def test_a_twin_episode_replayed_from_its_sidecar_reproduces_the_recorded_outcome(captured):
    from twin.dataset.reader import open_dataset, read_episodes
    from twin.dataset.replay import compare, replay_episode

    _, _, path, _ = captured
    ep = read_episodes(open_dataset(path))[0]
    got = replay_episode(ep)
    assert len(got) == len(ep.removals) >= 1
    for rec, rep in zip(ep.removals, got, strict=True):
        assert rep["state_matches"]
        assert compare(rec, rep) == []
    # and the comparison can fail: a different recorded outcome is reported
    ep.removals[0].disturbance_m += 1e-4
    assert compare(ep.removals[0], got[0]) == [f"disturbance_m: recorded {ep.removals[0].disturbance_m}, "
                                               f"replayed {got[0]['disturbance_m']}"]


def test_inspect_with_episode_summarises_that_episode_only(capsys):
    from twin import cli

    assert cli.main(["dataset", "inspect", str(DATA), "--json"]) == 0
    every = json.loads(capsys.readouterr().out)
    assert every["episodes"] == len(every["per_episode"]) > 3
    assert cli.main(["dataset", "inspect", str(DATA), "--episode", "3", "--json"]) == 0
    one = json.loads(capsys.readouterr().out)
    assert one["episodes"] == every["episodes"]  # the dataset's totals stay the dataset's
    assert one["per_episode"] == [every["per_episode"][3]]


def test_inspect_splits_the_disturbance_by_outcome_and_object_kind(capsys):
    from twin import cli
    from twin.dataset.reader import open_dataset, read_episodes

    assert cli.main(["dataset", "inspect", str(DATA), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    removals = [r for e in read_episodes(open_dataset(DATA)) for r in e.removals]
    for table in ("by_outcome", "by_kind"):
        rows = out[table]
        assert sum(a["removals"] for a in rows.values()) == len(removals) == sum(
            r["removals"] for r in out["per_episode"])
        assert sum(a["successes"] for a in rows.values()) == sum(r.success for r in removals)
        assert sum(a["D_total_m"] for a in rows.values()) == pytest.approx(
            sum(r["D_total_m"] for r in out["per_episode"]), abs=1e-3)
        shares = [a["D_total_m"] for a in rows.values()]
        assert shares == sorted(shares, reverse=True)  # the biggest contributor first
    assert set(out["by_kind"]) == {"box"}  # the offset cell's cuboids
    assert out["by_outcome"].get("success", {}).get("successes") == sum(r.success for r in removals)
    assert cli.main(["dataset", "inspect", str(DATA)]) == 0
    assert "D_total by outcome: " in capsys.readouterr().out


def test_fine_tuning_on_a_small_committed_dataset_lowers_the_held_out_loss():
    import torch

    from policies.dataset_train import FinetuneConfig, finetune, logged_removals
    from policies.weights import load_critic, shipped_weights
    from twin.dataset.reader import open_dataset, read_episodes

    torch.set_num_threads(1)  # a small network: one thread (contended threads are slower on a shared machine)
    size = sum(p.stat().st_size for p in DATA.rglob("*") if p.is_file())
    assert size < 1_000_000
    episodes = read_episodes(open_dataset(DATA))
    assert {e.meta["source"] for e in episodes} == {"emulated"}
    start, _ = load_critic(shipped_weights("physical"))
    data = logged_removals(episodes, "extended")
    _, curve, facts = finetune(start, data, FinetuneConfig(epochs=30, lr=3e-4, seed=0))
    assert curve[0]["epoch"] == 0 and facts["start_val_huber"] == curve[0]["val_huber"]
    assert facts["best_epoch"] > 0 and facts["best_val_huber"] < 0.9 * facts["start_val_huber"], facts
    again = finetune(start, data, FinetuneConfig(epochs=30, lr=3e-4, seed=0))[2]
    assert again["best_val_huber"] == facts["best_val_huber"]  # seeded


def test_the_offset_cell_differs_and_is_seeded():
    """Same seed, same cell (bit for bit); another seed, other factors; and a removal's outcome
    changes against the twin's on the same scenario."""
    from twin.rl.env import RemovalEnv
    from twin.sim.offsets import PhysicsOffsets

    a, b, c = PhysicsOffsets(seed=0), PhysicsOffsets(seed=0), PhysicsOffsets(seed=1)
    assert all(np.array_equal(x, y) for x, y in zip(a.factors(30), b.factors(30), strict=True))
    assert not np.allclose(a.factors(30)[0], c.factors(30)[0])

    def first_removal(cell: PhysicsOffsets | None) -> tuple[dict, float, int]:
        env = RemovalEnv(mode="physical", source="truth", physics=cell)
        env.reset(seed=0, options={"scenario": "pyramid", "scenario_seed": 3})
        assert env.last is not None and env.scenario is not None
        scene = env.scenario.scene
        mass = float(scene.model.body_mass[scene.body_id(scene.object_names[0])])
        top = max((i for i, x in enumerate(env.last.boxes) if x is not None), key=lambda i: env.last.boxes[i].pos[2])
        out = env.remove_slot(top).to_json()
        env.close()
        return out, mass, len(scene.object_names)

    twin, m0, _ = first_removal(None)
    cell, m1, n = first_removal(a)
    cell2, m2, _ = first_removal(b)
    assert m1 == m2 != m0 and m1 / m0 == pytest.approx(a.factors(n)[1][0])
    assert cell2 == {**cell, "wall_time_s": cell2["wall_time_s"]}  # seeded: the same removal, bit for bit
    assert abs(cell["disturbance_m"] - twin["disturbance_m"]) > 1e-3  # measured: 6.0 mm on the twin, 3.3 mm here


def test_hugging_face_datasets_reads_it_with_lerobots_features():
    """LeRobot loads the Parquet with Hugging Face ``datasets`` and features built from
    ``info.json`` (a (1,) shape a Value, 1-D a Sequence, 2-D an Array2D) and the tasks with pandas.
    Skipped where those are not installed (not in this project's environment; `lerobot` itself
    does not install beside torch 2.13, docs/dataset.md)."""
    datasets = pytest.importorskip("datasets")
    pd = pytest.importorskip("pandas")
    info = json.loads((DATA / "meta/info.json").read_text())
    feats = {}
    for key, ft in info["features"].items():
        shape = tuple(ft["shape"])
        if ft["dtype"] == "video":
            continue
        feats[key] = (datasets.Value(ft["dtype"]) if shape == (1,) else
                      datasets.Sequence(datasets.Value(ft["dtype"]), length=shape[0]) if len(shape) == 1 else
                      datasets.Array2D(shape, ft["dtype"]))
    data = datasets.load_dataset("parquet", data_files=str(DATA / "data/chunk-000/file-000.parquet"), split="train",
                                 features=datasets.Features(feats))
    assert len(data) == info["total_frames"]
    assert np.asarray(data[5]["observation.depth"]).shape == tuple(info["features"]["observation.depth"]["shape"])
    tasks = pd.read_parquet(DATA / "meta/tasks.parquet")
    assert list(tasks["task_index"]) == list(range(info["total_tasks"]))
    assert all(t.startswith("remove objects from the ") for t in tasks.index)


def test_eval_dataset_holds_every_trial_with_the_outcomes_of_its_records(tmp_path):
    """``eval --dataset``: each trial's episode (one physical stack episode per policy, two
    removals) in one dataset, in task order, with the removals its trial record counted."""
    from policies.eval_files import read_records
    from twin.cli import main
    from twin.dataset.reader import open_dataset, read_episodes

    out, ds = tmp_path / "ev", tmp_path / "ds"
    assert main(["eval", "--scenarios", "stack", "--policies", "geometric,random", "--trials", "1",
                 "--mode", "physical", "--max-steps", "2", "--out", str(out), "--dataset", str(ds), "--json"]) == 0
    records = read_records(out / "trials.jsonl")
    episodes = read_episodes(open_dataset(ds))
    assert [e.meta["policy"] for e in episodes] == ["geometric", "random"]
    for rec, ep in zip(sorted(records, key=lambda r: r["policy"]), episodes, strict=True):
        assert len(ep.removals) == rec["attempts"] and ep.meta["scenario_seed"] == rec["scenario_seed"]
        assert sum(r.success for r in ep.removals) == rec["removals"]
        assert sum(r.disturbance_m for r in ep.removals) == pytest.approx(rec["disturbance_m"], abs=1e-6)
        assert len(ep.frames.rgb) > 10  # frames of the whole episode, not only the decisions

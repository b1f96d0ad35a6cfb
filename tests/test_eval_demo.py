"""Baselines run episodes; `clutternav eval` writes all outputs; score and demo work end to end."""

from __future__ import annotations

import json
import math

import pytest

from policies.registry import make_policy
from policies.weights import load_critic, shipped_weights
from twin.cli import main
from twin.rl.env import RemovalEnv
from twin.rl.episode import run_episode


@pytest.fixture(scope="module")
def critic():
    return load_critic(shipped_weights("delete"))[0]


def test_policies_differ_where_the_pile_makes_them_differ():
    """Pyramid, any object may be deleted (the paper's setting), seeds 1000-1002 — a pile where
    the choice matters (in a stack only the top can go, so every policy is the same there). With
    the default critic (extended features) and the SAC+HER weights, every informed policy reaches
    the target in far fewer removals than random choices (57 here); ClutterNav (18) also beats its
    own critic used alone (conservative, 68), so its influence term does work. An untrained critic, a planner that
    ignores the target, or a policy that chooses at random would fail these."""
    from policies.evaluation import EvalConfig, run_all

    cfg = EvalConfig(("pyramid",), ("clutternav", "random", "conservative", "geometric", "sac_her"), trials=3,
                     mode="delete", seed0=1000, feasibility=False)
    records = run_all(cfg, 1, progress=False)
    assert all(r["success"] and not r["error"] for r in records)
    removals = {p: sum(r["removals"] for r in records if r["policy"] == p) for p in cfg.policies}
    assert removals["clutternav"] < 0.75 * removals["conservative"], removals
    assert removals["clutternav"] < 0.75 * removals["random"], removals
    assert removals["geometric"] < 0.5 * removals["random"], removals
    assert removals["sac_her"] < 0.5 * removals["random"], removals


def test_clutternav_records_its_decision(critic):
    env = RemovalEnv(mode="delete")
    pol = make_policy("clutternav", critic, env)
    res = run_episode(env, pol, "clutternav", "stack", 7, max_steps=12, decision_info=pol.info)
    d = res.steps[0].decision
    assert {"q", "influence", "score", "choice"} <= set(d)
    assert d["choice"] == res.steps[0].slot  # the recorded decision is the removal that happened


def test_eval_writes_all_outputs(tmp_path, capsys):
    out = tmp_path / "ev"
    args = ["eval", "--scenarios", "stack", "--policies", "clutternav,random", "--trials", "2", "--out", str(out),
            "--json"]
    assert main(args) == 0
    res = json.loads(capsys.readouterr().out)
    assert {r["policy"] for r in res["results"]} == {"clutternav", "random"}
    for r in res["results"]:
        assert set(r) >= {"scenario", "policy", "trials", "removals_mean", "removals_std", "disturbance_mean_m",
                          "disturbance_std_m", "success_rate"}
        assert r["trials"] == 2
    for f in ("results.json", "results.csv", "results.md", "results.png"):
        assert (out / f).stat().st_size > 0
    md = (out / "results.md").read_text()
    assert "paper" in md
    assert "Weights: critic `critic_delete_extended.pt` (trained on delete removals" in md  # which critic made them
    # the same command again resumes from the trial log (nothing left to run) ...
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out)["resumed"] == 4
    # ... --report regenerates the set from the trial log and keeps the command that made the trials
    first = json.loads((out / "results.json").read_text())["command"]
    assert main(["eval", "--report", str(out), "--json"]) == 0
    capsys.readouterr()
    assert json.loads((out / "results.json").read_text())["command"] == first and "--report" not in first
    # ... another configuration in the same folder is refused, naming --overwrite
    assert main([*args[:-3], "--seed", "7", "--out", str(out)]) == 2
    assert "--overwrite" in capsys.readouterr().err


@pytest.mark.parametrize("args, message", [
    (["--policies", "greedy"], "unknown policy 'greedy'"),
    (["--scenarios", "heap"], "unknown scenario 'heap'"),
    (["--trials", "0"], "--trials must be in 1..10000"),
    (["--workers", "64"], "--workers must be within"),
])
def test_eval_bad_input(tmp_path, capsys, args, message):
    assert main(["eval", "--out", str(tmp_path / "x"), *args]) == 2
    assert message in capsys.readouterr().err


def test_score_prints_every_object(capsys):
    assert main(["score", "--scenario", "pyramid", "--seed", "1", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert len(res["objects"]) == 30
    assert all({"name", "q", "influence", "score"} <= set(o) for o in res["objects"])
    assert res["choice"] in {o["name"] for o in res["objects"]}


def test_demo_short_run_writes_a_readable_recording(tmp_path, capsys):
    from twin.viz import read_recording

    rrd = tmp_path / "demo.rrd"
    assert main(["demo", "--max-steps", "1", "--rrd", str(rrd), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["attempts"] == 1
    contents = read_recording(rrd)
    names = " ".join(contents.entities)
    for part in ("charts/removability_Q", "charts/score_S", "perception/points", "perception/boxes", "twin/"):
        assert part in names, f"{part} missing from the demo recording"


def test_every_policy_is_tested_against_both_clutternav_planners():
    """The report's paired tests: each other policy against the paper's planner and against its
    exposure variant, on the same seeds; a clear difference gives a small p, equal runs none."""
    from policies.evaluation import EvalConfig, aggregate
    from policies.report import markdown

    cfg = EvalConfig(("clutter",), ("clutternav", "clutternav_exposure", "geometric"), trials=8, mode="physical")
    base = {"scenario": "clutter", "success": True, "error": "", "attempts": 1, "failures": {}, "moved": 0,
            "sim_time_s": 1.0, "wall_time_s": 1.0, "end": "target", "moved_far": 0, "pushes": 0}
    records = []
    for k in range(8):
        plan = (("clutternav", 9 + k % 3), ("clutternav_exposure", 4 + k % 2), ("geometric", 9 + k % 3))
        for policy, removals in plan:
            records.append({**base, "policy": policy, "trial": k, "scenario_seed": 3000 + k, "removals": removals,
                            "disturbance_m": 0.01 * removals})
    rows = {r["policy"]: r for r in aggregate(records, cfg)}
    geo = rows["geometric"]
    assert geo["vs_clutternav_exposure"]["removals"]["pairs"] == 8
    assert geo["vs_clutternav_exposure"]["removals"]["p_value"] < 0.01  # always 5 more
    assert geo["vs_clutternav"]["removals"]["mean_difference"] == 0  # the same removals: no test
    assert math.isnan(geo["vs_clutternav"]["removals"]["p_value"])
    assert "vs_clutternav_exposure" not in rows["clutternav_exposure"]
    text = markdown(list(rows.values()), cfg, "clutternav eval ...", 0, records)
    assert "p removals vs ClutterNav-E (exposure)" in text and "p removals vs ClutterNav |" in text

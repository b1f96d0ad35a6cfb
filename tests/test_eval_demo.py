"""Baselines run episodes; `clutternav eval` writes all outputs; score and demo work end to end."""

from __future__ import annotations

import json

import pytest

from policies.registry import POLICIES, make_policy
from policies.weights import load_critic, shipped_weights
from twin.cli import main
from twin.rl.env import RemovalEnv
from twin.rl.episode import run_episode


@pytest.fixture(scope="module")
def critic():
    return load_critic(shipped_weights("delete"))[0]


@pytest.mark.parametrize("name", [p for p in POLICIES if p != "sac_her"])
def test_each_policy_runs_a_delete_episode(critic, name):
    env = RemovalEnv(mode="delete")
    pol = make_policy(name, critic, env)
    res = run_episode(env, pol, name, "stack", 7, max_steps=12, decision_info=pol.info)
    assert res.success, f"{name} did not reach the target in the stack"
    assert res.removals >= 1 and res.disturbance_m >= 0.0
    if name == "clutternav":
        d = res.steps[0].decision
        assert {"q", "influence", "score", "choice"} <= set(d)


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
    assert "Weights: critic `critic_delete.pt` (trained on delete removals" in md  # which critic made the numbers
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

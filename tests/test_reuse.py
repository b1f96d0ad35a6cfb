"""`clutternav eval --reuse DIR`: the trials of policies that ignore the critic come from an
earlier run, only under the same settings, and only while this code still reproduces them."""

from __future__ import annotations

import json
import shutil

import pytest

from policies.reuse import MEASURED
from twin.cli import main

BASE = ["eval", "--scenarios", "pyramid", "--policies", "clutternav,random,geometric", "--trials", "2",
        "--any-object", "--json"]


def _records(folder) -> dict:
    rows = [json.loads(line) for line in (folder / "trials.jsonl").read_text().splitlines()]
    return {(r["scenario"], r["policy"], r["trial"]): r for r in rows}


@pytest.fixture(scope="module")
def earlier(tmp_path_factory):
    """A run with the paper-feature critic: the one whose critic-free trials get reused."""
    out = tmp_path_factory.mktemp("reuse") / "earlier"
    assert main([*BASE, "--weights", "policies/weights/critic_delete_paper.pt", "--out", str(out)]) == 0
    return out


def test_critic_free_trials_are_carried_over_and_the_rest_is_run(earlier, tmp_path, capsys):
    capsys.readouterr()
    out = tmp_path / "now"
    assert main([*BASE, "--reuse", str(earlier), "--out", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert (summary["reused"], summary["resumed"]) == (4, 0)  # random and geometric, 2 trials each
    old, new = _records(earlier), _records(out)
    assert set(new) == set(old)
    for key, rec in new.items():
        if key[1] == "clutternav":  # reads the critic: run again with the other weights
            assert "reused_from" not in rec
        else:
            assert rec["reused_from"] == str(earlier)
            assert all(rec.get(k) == old[key].get(k) for k in MEASURED)
    checked = sorted(k for k, r in new.items() if r.get("reuse_checked"))
    assert checked == [("pyramid", "geometric", 0), ("pyramid", "random", 0)]  # one re-run per reused policy
    md = (out / "results.md").read_text()
    assert f"Random 2 from `{earlier}` (1 re-run and equal)" in md


def test_a_record_this_code_does_not_reproduce_refuses_the_reuse(earlier, tmp_path, capsys):
    doctored = tmp_path / "doctored"
    shutil.copytree(earlier, doctored)
    lines = [json.loads(line) for line in (doctored / "trials.jsonl").read_text().splitlines()]
    for r in lines:
        if (r["policy"], r["trial"]) == ("random", 0):
            r["removals"] += 1  # a consistent record (removals <= attempts), just not this code's
            r["attempts"] += 1
            tally = next(iter(r["by_kind"].values()))  # ... whose split by object kind adds up too
            tally["attempts"] += 1
            tally["removed"] += 1
    (doctored / "trials.jsonl").write_text("".join(json.dumps(r) + "\n" for r in lines))
    out = tmp_path / "now"
    capsys.readouterr()
    assert main([*BASE, "--reuse", str(doctored), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "pyramid/random/0 does not reproduce" in err and "removals" in err
    assert not (out / "config.json").exists()  # refused before anything was written


@pytest.mark.parametrize("change, message", [
    (["--max-steps", "30"], "max_steps: 40 there, 30 now"),
    (["--seed", "1001"], "seed0: 1000 there, 1001 now"),
])
def test_other_settings_are_refused(earlier, tmp_path, capsys, change, message):
    capsys.readouterr()
    assert main([*BASE, *change, "--reuse", str(earlier), "--out", str(tmp_path / "now")]) == 2
    assert message in capsys.readouterr().err


def test_a_run_that_recorded_a_dataset_can_be_reused_without_one(earlier, tmp_path, capsys):
    """Where the earlier run kept its episodes (`eval --dataset`) is no setting of what it measured."""
    with_ds = tmp_path / "with_ds"
    shutil.copytree(earlier, with_ds)
    cfg = json.loads((with_ds / "config.json").read_text())
    cfg["episodes_dir"] = str(with_ds / "episodes")
    (with_ds / "config.json").write_text(json.dumps(cfg))
    capsys.readouterr()
    assert main([*BASE, "--reuse", str(with_ds), "--out", str(tmp_path / "now")]) == 0
    assert json.loads(capsys.readouterr().out)["reused"] == 4


def test_reuse_of_the_out_folder_itself_is_refused(earlier, capsys):
    capsys.readouterr()
    assert main([*BASE, "--reuse", str(earlier), "--out", str(earlier)]) == 2
    assert "--reuse names the --out folder itself" in capsys.readouterr().err

"""The evaluation folder's readers (`policies.eval_files`) and the trial log's partial line.

* every committed results folder reads through the declared schemas (the readers accept what
  this project wrote, including files from before ``format`` and ``lookahead_budget`` existed);
* a run's ``config.json`` carries its format version and reads back as the same configuration;
* a last line cut off by a kill is skipped on reading and removed before the next append, so the
  next record starts its own line (a torn line in the middle is refused as corruption).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from policies.eval_files import FORMAT, load_config, read_config, read_records, read_results
from policies.evaluation import EvalConfig
from policies.trial_log import TrialLog, config_dict, prepare, read_trials
from tests.bad_files import RECORD
from twin.errors import DataError

RESULTS = Path(__file__).resolve().parent.parent / "results"


@pytest.mark.parametrize("folder", sorted(p.parent for p in RESULTS.rglob("config.json")), ids=lambda p: p.name)
def test_committed_results_read_through_the_schemas(folder: Path):
    cfg = load_config(folder / "config.json")
    records = read_records(folder / "trials.jsonl")
    assert records and {r["scenario"] for r in records} <= set(cfg.scenarios)
    assert {r["policy"] for r in records} <= set(cfg.policies)


def test_config_records_its_format_and_reads_back_as_the_same_configuration(tmp_path: Path):
    cfg = EvalConfig(("stack",), ("random",), 2, seed0=7, lookahead_budget=5)
    prepare(tmp_path, cfg, overwrite=False)
    assert json.loads((tmp_path / "config.json").read_text())["format"] == FORMAT
    assert load_config(tmp_path / "config.json") == cfg
    assert prepare(tmp_path, cfg, overwrite=False) == {}  # the same configuration resumes


def test_a_config_from_before_the_format_field_takes_the_defaults(tmp_path: Path):
    old = {k: v for k, v in config_dict(EvalConfig(("stack",), ("random",), 1)).items()
           if k not in ("lookahead_budget", "weights_sha256")}
    (tmp_path / "config.json").write_text(json.dumps(old))
    assert read_config(tmp_path / "config.json")["lookahead_budget"] == 24


def test_the_extended_search_defaults_to_the_modes_and_an_old_physical_run_reads_without_it(tmp_path: Path):
    """A config built in Python gets what ``clutternav eval`` gives (on for physical runs, off for
    deletion), an explicit choice stays, and a physical run recorded before the search existed
    (no key) reads back as run without it: resuming it must not change its skill."""
    assert EvalConfig(("stack",), ("random",), 1, mode="physical").extended_search is True
    assert EvalConfig(("stack",), ("random",), 1, mode="delete").extended_search is False
    assert EvalConfig(("stack",), ("random",), 1, mode="physical", extended_search=False).skill().extended is None
    assert EvalConfig(("stack",), ("random",), 1, mode="physical").skill().extended is not None
    old = {k: v for k, v in config_dict(EvalConfig(("stack",), ("random",), 1, mode="physical")).items()
           if k != "extended_search"}
    (tmp_path / "config.json").write_text(json.dumps(old))
    assert load_config(tmp_path / "config.json").extended_search is False


def test_a_torn_last_line_is_skipped_and_cut_before_the_next_append(tmp_path: Path):
    log = tmp_path / "trials.jsonl"
    log.write_text(json.dumps(RECORD) + "\n" + json.dumps({**RECORD, "trial": 1})[:40])  # killed mid-line
    assert list(read_trials(tmp_path)) == [("stack", "random", 0)]
    with TrialLog(tmp_path) as t:
        t.append({**RECORD, "trial": 1})
    assert [r["trial"] for r in read_records(log)] == [0, 1]


def test_a_complete_last_record_without_newline_is_kept_when_appending(tmp_path: Path):
    log = tmp_path / "trials.jsonl"
    log.write_text(json.dumps(RECORD))
    with TrialLog(tmp_path) as t:
        t.append({**RECORD, "trial": 1})
    assert [r["trial"] for r in read_records(log)] == [0, 1]


def test_a_torn_line_in_the_middle_is_refused_with_its_line_number(tmp_path: Path):
    log = tmp_path / "trials.jsonl"
    torn = json.dumps(RECORD)[:30]
    log.write_text(json.dumps(RECORD) + "\n" + torn + "\n" + json.dumps({**RECORD, "trial": 1}) + "\n")
    with pytest.raises(DataError, match=r"trials.jsonl line 2: not JSON"):
        read_records(log)


@pytest.mark.parametrize("sidecar", ["[1, 2]", '{"feature_names": 7}', '{"extra": "x", "steps": 3}', "garbage"])
def test_a_doctored_weights_sidecar_only_shortens_the_report_line(sidecar: str, tmp_path: Path, capsys):
    from twin.cli import main

    weights = tmp_path / "c.pt"
    weights.write_bytes(b"not read by the report")
    weights.with_suffix(".json").write_text(sidecar)  # the human-readable sidecar, doctored
    cfg = {"format": FORMAT, **config_dict(EvalConfig(("stack",), ("clutternav",), 1, weights=str(weights)))}
    (tmp_path / "config.json").write_text(json.dumps(cfg))
    (tmp_path / "trials.jsonl").write_text(json.dumps({**RECORD, "policy": "clutternav"}) + "\n")
    assert main(["eval", "--report", str(tmp_path), "--json"]) == 0, capsys.readouterr().err
    assert "Weights: critic `c.pt`" in (tmp_path / "results.md").read_text()


def test_the_schemas_declare_every_field_the_writers_write():
    """A field added to `EvalConfig` or to the episode record must be declared (else the readers
    refuse the files this code writes): this test names the one missing."""
    from dataclasses import fields

    from policies.eval_files import CONFIG_SCHEMA, RECORD_SCHEMA
    from twin.rl.episode import EpisodeResult

    assert set(CONFIG_SCHEMA.fields) == {f.name for f in fields(EvalConfig)} | {"format"}
    written = {f.name for f in fields(EpisodeResult)} - {"steps"}  # + the trial's bookkeeping (run_task, backends)
    assert written | {"trial", "traceback", "starts", "reused_from", "reuse_checked"} == set(RECORD_SCHEMA.fields)


@pytest.mark.parametrize("path", sorted(RESULTS.rglob("results.json")), ids=lambda p: p.parent.name)
def test_committed_results_json_reads_through_its_schema(path: Path):
    data = read_results(path)
    assert data["results"] and {r["scenario"] for r in data["results"]} <= set(data["config"]["scenarios"])


@pytest.mark.parametrize(("change", "message"), [
    (lambda d: {**d, "results": "many"}, "field 'results' must be a list, got a string"),
    (lambda d: {**d, "results": [{**d["results"][0], "success_rate": 1.5}]},
     "field 'results' item 0: field 'success_rate' must be in [0.0, 1.0], got 1.5"),
    (lambda d: {k: v for k, v in d.items() if k != "config"}, "field 'config' of the eval results is missing"),
    (lambda d: [d], "expected a JSON object (eval results), got a list"),
])
def test_results_table_refuses_a_doctored_results_json_in_one_line(tmp_path: Path, capsys, change, message):
    """scripts/results_table.py reads results.json through `RESULTS_SCHEMA` (a KeyError / TypeError before)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("results_table", RESULTS.parent / "scripts" / "results_table.py")
    assert spec is not None and spec.loader is not None
    table = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(table)
    data = json.loads((RESULTS / "delete" / "results.json").read_text())
    (tmp_path / "results.json").write_text(json.dumps(change(data)))
    assert table.main([str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


@pytest.mark.parametrize(("tally", "message"), [
    ({"box": {"attempts": 3}}, "key 'box': field 'removed' of the object kind tally is missing"),
    ({"box": {"attempts": -1, "removed": 0}}, "key 'box': field 'attempts' must be in 0..inf, got -1"),
    ({"box": [1, 2]}, "expected a JSON object (object kind tally), got a list"),
    ({"box": {"attempts": 1, "removed": 2}}, "field 'by_kind' key 'box': more removed than attempts"),
    ({"box": {"attempts": 99, "removed": 0}}, "field 'by_kind' counts 99 attempts, the record"),
])
def test_a_doctored_per_kind_tally_is_refused_in_one_line(tmp_path: Path, capsys, tally, message):
    """`by_kind` is read through its schema and must add up to the record's own counts."""
    import shutil

    from twin.cli import main

    folder = tmp_path / "run"
    shutil.copytree(RESULTS / "ycb_physical_settings10", folder)
    lines = (folder / "trials.jsonl").read_text().splitlines()
    first = json.loads(lines[0])
    assert "by_kind" in first  # the committed run splits its attempts by kind
    lines[0] = json.dumps({**first, "by_kind": tally})
    (folder / "trials.jsonl").write_text("\n".join(lines) + "\n")
    before = (folder / "results.md").read_bytes()
    capsys.readouterr()
    assert main(["eval", "--report", str(folder)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert (folder / "results.md").read_bytes() == before  # nothing rewritten

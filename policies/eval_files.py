"""The evaluation folder's two files, declared once: ``config.json`` and ``trials.jsonl``.

Every command that reads them (``eval --report``, a resumed ``eval``, ``eval --reuse``) reads
through `read_config` and `read_records`, so a doctored or foreign file is one line naming the
file and the field (`twin.schema`), never a traceback or a report of nonsense.

* ``config.json`` — an `EvalConfig` as JSON plus ``format`` (`FORMAT`; files written before
  the field existed are version 1). ``scenarios``, ``policies`` and ``trials`` are required; a
  key newer than the file is absent and takes its `EvalConfig` default (the run behaved so).
* ``results.json`` — what `policies.report.write_all` writes: the configuration (with the
  execution keys), the command, a row per scenario and policy (`ROW_SCHEMA`: the fields the
  tables read; means and rates finite or NaN where nothing was measured) and the trial records.
* ``trials.jsonl`` — one record per trial: the trial's key (``scenario``, ``policy``,
  ``trial``, ``scenario_seed``) and ``error`` always; a trial that ran (``error`` empty) also
  carries what it measured (`MEASURED_REQUIRED`: counts >= 0, distances and times finite >= 0).
"""

from __future__ import annotations

from dataclasses import MISSING, fields
from pathlib import Path
from typing import Any

from policies.evaluation import EvalConfig
from twin.args import SEED_MAX
from twin.errors import DataError
from twin.rl.episode import ENDS
from twin.schema import Schema, boolean, dict_of, integer, list_of, number, optional, read_json, read_jsonl, text

FORMAT = "clutternav-eval/1"
FORMATS = (FORMAT,)  # versions this code reads

_name = text(non_empty=True)
_count = integer(0)
CONFIG_SCHEMA = Schema("eval config", {
    "format": text(FORMATS),
    "scenarios": list_of(_name, min_len=1), "policies": list_of(_name, min_len=1),
    "trials": integer(1, 10000), "mode": text(("delete", "physical")), "source": text(("truth", "perception")),
    "seed0": integer(0, SEED_MAX), "max_steps": integer(1, 1000), "weights": optional(_name),
    "objects": optional(integer(1, 1000)), "ycb_dir": optional(_name), "feasibility": boolean,
    "predict": integer(0, 1000), "predict_mode": text(("snapshot", "shadow")), "push": boolean,
    "push_length": number(0.0, 1.0), "contact_force": number(0.0, 1000.0),
    "lookahead_budget": integer(1, 100000), "weights_sha256": text(), "fault_kill_once": text(),
    "episodes_dir": text(), "extended_search": boolean,
}, required=frozenset({"scenarios", "policies", "trials"}))

KIND_TALLY = Schema("object kind tally", {"attempts": _count, "removed": _count},
                    required=frozenset({"attempts", "removed"}))
MEASURED_REQUIRED = ("success", "removals", "attempts", "failures", "disturbance_m", "sim_time_s", "wall_time_s")
RECORD_SCHEMA = Schema("trial record", {
    "scenario": _name, "policy": _name, "trial": integer(0, 10000), "scenario_seed": integer(0, SEED_MAX),
    "error": text(), "traceback": text(), "starts": integer(1), "reused_from": text(), "reuse_checked": boolean,
    "mode": text(("delete", "physical")), "source": text(("truth", "perception")), "target": text(),
    "success": boolean, "removals": _count, "attempts": _count, "failures": dict_of(_count),
    "disturbance_m": number(0.0), "moved": _count, "sim_time_s": number(0.0), "wall_time_s": number(0.0),
    "end": text((*ENDS, "")), "stuck_reason": text(), "stuck_objects": dict_of(text()), "moved_far": _count,
    "pushes": _count, "predictions": _count, "prediction_matches": _count, "by_kind": dict_of(KIND_TALLY.check),
}, required=frozenset({"scenario", "policy", "trial", "error"}))


def _defaults() -> dict[str, Any]:
    out = {}
    for f in fields(EvalConfig):
        if f.default is not MISSING:
            out[f.name] = f.default
    return out


def checked_config(raw: Any, where: str) -> dict[str, Any]:
    """A configuration (``config.json``'s content, or the ``config`` of a ``results.json``)
    checked, without ``format``, absent keys at their defaults, lists as lists (the form
    `policies.trial_log.config_dict` writes).

    :param raw: the parsed JSON value.
    :param where: the file it came from, named in the error of a bad field.
    """
    data = CONFIG_SCHEMA.read(raw, where)
    data.pop("format", None)
    # a run recorded before the extended grasp search existed ran without it (not the mode's default)
    merged = {**_defaults(), "extended_search": False, **data}
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in merged.items()}


def read_config(path: Path) -> dict[str, Any]:
    """``config.json`` checked (`checked_config`)."""
    return checked_config(read_json(path), str(path))


def as_config(data: dict[str, Any]) -> EvalConfig:
    """A checked configuration dict (`checked_config`) as the `EvalConfig` it records."""
    fields_: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    return EvalConfig(**fields_)


def load_config(path: Path) -> EvalConfig:
    """``config.json`` as the `EvalConfig` it records."""
    return as_config(read_config(path))


def check_record(rec: dict[str, Any], where: str) -> dict[str, Any]:
    """A record that passed `RECORD_SCHEMA` and, when it ran, carries what it measured."""
    if not rec["error"]:
        missing = [k for k in MEASURED_REQUIRED if k not in rec]
        if missing:
            raise DataError(f"{where}: field {missing[0]!r} of the trial record is missing (the trial ran: "
                            f"error is empty)")
        if rec["removals"] > rec["attempts"]:
            raise DataError(f"{where}: field 'removals' ({rec['removals']}) exceeds 'attempts' ({rec['attempts']})")
        if "by_kind" in rec:  # the split of the attempts by object kind adds up to the record's counts
            over = [k for k, t in rec["by_kind"].items() if t["removed"] > t["attempts"]]
            if over:
                raise DataError(f"{where}: field 'by_kind' key {over[0]!r}: more removed than attempts")
            for key, total in (("attempts", "attempts"), ("removed", "removals")):
                got = sum(t[key] for t in rec["by_kind"].values())
                if got != rec[total]:
                    raise DataError(f"{where}: field 'by_kind' counts {got} {key}, the record {rec[total]} {total}")
    return rec


def read_records(path: Path) -> list[dict[str, Any]]:
    """Every record of ``trials.jsonl`` checked (a last line cut off by a kill is skipped)."""
    return [check_record(rec, where) for where, rec in read_jsonl(path, RECORD_SCHEMA)]


_mean = number(nan=True)
ROW_SCHEMA = Schema("result row", {
    "scenario": _name, "policy": _name, "trials": _count, "crashed": _count, "removals_mean": _mean,
    "removals_std": _mean, "disturbance_mean_m": _mean, "disturbance_std_m": _mean,
    "success_rate": number(0.0, 1.0, nan=True), "stuck": _count, "capped": _count,
}, required=frozenset({"scenario", "policy", "trials", "removals_mean", "success_rate"}), open=True)
RESULTS_SCHEMA = Schema("eval results", {
    "config": Schema("eval config", CONFIG_SCHEMA.fields, CONFIG_SCHEMA.required, open=True).check,
    "command": text(), "results": list_of(ROW_SCHEMA.check), "trials": list_of(RECORD_SCHEMA.check),
}, required=frozenset({"config", "results"}))


def read_results(path: Path) -> dict[str, Any]:
    """``results.json`` checked (`RESULTS_SCHEMA`), lists as lists and rows as dicts."""
    data = RESULTS_SCHEMA.read(read_json(path), str(path))
    data["config"] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in data["config"].items()}
    data["results"] = [dict(r) for r in data["results"]]
    data["trials"] = [dict(r) for r in data.get("trials", ())]
    return data

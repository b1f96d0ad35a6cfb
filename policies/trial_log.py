"""Evaluation runs that survive interruption: ``config.json`` + ``trials.jsonl`` in ``--out``.

* ``config.json`` — the run's configuration (`EvalConfig` as JSON), written (atomically) before
  the first trial. A later run into the same folder must have the same configuration: it then
  *resumes* (the trials already in the log are skipped); a different one is refused with the
  keys that differ, unless ``--overwrite`` (which clears the folder's run files first).
* ``trials.jsonl`` — one JSON record per finished trial, appended and flushed (``fsync``) as
  each trial finishes, so a killed run loses at most the trials in flight. A trailing partial
  line (the process died mid-write) is ignored on reading and cut off before the next append; a
  record is keyed by ``(scenario, policy, trial)`` and a key seen twice keeps its first record.

Both files are read through `policies.eval_files` (declared schemas, format version): a
doctored or foreign file is one line naming the file and the field.

The report (`policies.report.write_all`) is regenerated from the log at the end of a run or by
``clutternav eval --report DIR``.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict
from pathlib import Path
from typing import Any

from policies.eval_files import FORMAT, read_config, read_records
from twin.errors import UsageError
from twin.io import write_json

CONFIG, TRIALS = "config.json", "trials.jsonl"
REPORT_FILES = ("results.json", "results.csv", "results.md", "results.png")
# Execution settings: they change how a run is carried out, not what it measures.
EXECUTION_KEYS = frozenset({"fault_kill_once"})

Key = tuple[str, str, int]


def key_of(record: dict[str, Any]) -> Key:
    return (str(record["scenario"]), str(record["policy"]), int(record["trial"]))


def config_dict(cfg: Any) -> dict[str, Any]:
    data = asdict(cfg)
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in data.items() if k not in EXECUTION_KEYS}


def read_trials(folder: Path) -> dict[Key, dict[str, Any]]:
    """The finished trials in ``folder/trials.jsonl`` (a partial last line is ignored)."""
    path = folder / TRIALS
    out: dict[Key, dict[str, Any]] = {}
    if not path.exists():
        return out
    for rec in read_records(path):
        out.setdefault(key_of(rec), rec)
    return out


def prepare(folder: Path, cfg: Any, overwrite: bool) -> dict[Key, dict[str, Any]]:
    """Check ``folder`` for this configuration and return the trials already done there. A run
    may be extended to more trials (the same settings otherwise): trial k's scenario seed is
    ``seed0 + k``, so the trials already there are the first ones of the longer run."""
    if folder.exists() and not folder.is_dir():
        raise UsageError(f"--out {folder} is a file, expected a folder")
    want = config_dict(cfg)
    cfg_path = folder / CONFIG
    if overwrite:
        for name in (CONFIG, TRIALS, *REPORT_FILES):
            (folder / name).unlink(missing_ok=True)
    elif cfg_path.exists():
        have = {k: v for k, v in read_config(cfg_path).items() if k not in EXECUTION_KEYS}
        diff = sorted(k for k in set(have) | set(want) if have.get(k) != want.get(k))
        if diff == ["trials"] and isinstance(have.get("trials"), int) and want["trials"] > have["trials"]:
            diff = []  # more trials: trial k keeps scenario seed seed0 + k, the run so far is its prefix
        if diff:
            shown = "; ".join(f"{k}: {have.get(k)!r} there, {want.get(k)!r} now" for k in diff[:4])
            raise UsageError(f"{folder} holds a run with a different configuration ({shown}); "
                             "use another --out or pass --overwrite")
    elif (folder / "results.json").exists():
        raise UsageError(f"{folder} holds an earlier run (results.json) without a trial log; "
                         "pass --overwrite to replace it")
    folder.mkdir(parents=True, exist_ok=True)
    if not os.access(folder, os.W_OK):
        raise UsageError(f"--out {folder} is not writable")
    done = read_trials(folder)  # a doctored log is refused before config.json is rewritten
    write_json(cfg_path, {"format": FORMAT, **want})
    return done


class TrialLog:
    """Appends finished trials to ``trials.jsonl`` (one line each, flushed to disk)."""

    def __init__(self, folder: Path) -> None:
        self.path = folder / TRIALS
        _cut_partial_line(self.path)
        self._fh = self.path.open("a", encoding="utf-8")

    def append(self, record: dict[str, Any]) -> None:
        self._fh.write(json.dumps(record, default=_plain) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> TrialLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _cut_partial_line(path: Path) -> None:
    """A last line without its newline: cut off when it is no JSON (a kill mid-write, which the
    reader skips too), else ended, so that the next record starts a line of its own."""
    if not path.is_file():
        return
    raw = path.read_bytes()
    if raw and not raw.endswith(b"\n"):
        start = raw.rfind(b"\n") + 1
        try:
            json.loads(raw[start:])
        except ValueError:
            with path.open("rb+") as fh:
                fh.truncate(start)
            return
        with path.open("ab") as fh:
            fh.write(b"\n")


def _plain(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, set | frozenset | tuple):
        return list(value)
    return str(value)

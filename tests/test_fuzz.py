"""The fuzz suite: every reader of the project, and every command's options, fed generated hostile input.

The property, for each reader: the input parses, or the reader raises the project's one-line
error (`twin.errors.ClutterNavError`, which the CLI turns into one line and exit code 2) — never
another exception (a traceback for the user), never a hang (each test has a timeout). For the
CLI's options: the parse succeeds, or it exits 2 with exactly one stderr line naming the
command. Generators: `tests/fuzz_inputs.py`; budget: ``HYPOTHESIS_PROFILE`` (``default``: 25
examples per test, derandomized, the whole file in well under 30 s; ``large``: 1000 per test,
random, run by ``make test-slow``). Every failure the fuzz found is a fixed case of
`tests/test_cli_bad_input.py` (the fix named there).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tests import fuzz_inputs as fz
from tests.bad_files import CONFIG, PARAMS, RECORD, STEP
from twin.errors import ClutterNavError

pytestmark = pytest.mark.timeout(300)

EPISODE = {"scenario": "stack", "seed": 1, "steps": [STEP, {**STEP, "slot": 0}]}
CALIBRATION = {"format": "clutternav-camera-calibration/1", "camera_serial": "123", "note": "",
               "T_base_cam": [[1.0, 0.0, 0.0, 0.5], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 1.0], [0, 0, 0, 1]]}
VALIDATION = {"format": "clutternav-critic-eval/1", "weights": "c.pt", "features": "extended", "trained_mode": "delete",
              "trained_steps": 100, "judged_mode": "delete", "seeds": "0-2",
              "results": [{"scenario": "stack", "scenes": 3, "objects_scored": 9, "spearman_mean": 0.5,
                           "spearman_min": 0.1, "spearman_ties_mean": 0.4, "spearman_feasible_mean": 0.5,
                           "best_in_top3": 1.0, "seeds": [0, 1, 2]}], "scenes": [{"seed": 0}]}
RESULTS = {"config": {k: v for k, v in CONFIG.items() if k != "format"}, "command": "clutternav eval",
           "results": [{"scenario": "stack", "policy": "random", "trials": 1, "crashed": 0, "removals_mean": 3.0,
                        "removals_std": 0.0, "disturbance_mean_m": 0.02, "disturbance_std_m": 0.0,
                        "success_rate": 1.0, "stuck": 0, "capped": 0}], "trials": [RECORD]}


@contextmanager
def written(name: str, body: bytes) -> Iterator[Path]:
    """``body`` in a fresh file ``name`` (which may hold a folder: ``a/b.json``)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(body)
        yield path


def clean(read: Callable[[Path], Any], path: Path) -> None:
    """The property: ``read(path)`` returns, or raises the project's error with a one-line message."""
    try:
        read(path)
    except ClutterNavError as exc:
        assert str(exc).strip(), "an error without a message"
        assert str(path.name) in str(exc) or str(path.parent.name) in str(exc), f"does not name the file: {exc}"


# ---- the project's own formats --------------------------------------------------------------
@given(fz.json_file(CONFIG))
def test_eval_config(body: bytes) -> None:
    from policies.eval_files import load_config

    with written("e/config.json", body) as p:
        clean(load_config, p)


@given(fz.jsonl_file(RECORD))
def test_trial_records(body: bytes) -> None:
    from policies.eval_files import read_records

    with written("e/trials.jsonl", body) as p:
        clean(read_records, p)


@given(fz.json_file(RESULTS))
def test_results_json(body: bytes) -> None:
    from policies.eval_files import read_results

    with written("e/results.json", body) as p:
        clean(read_results, p)


@given(fz.json_file(EPISODE))
def test_episode_json_for_figures(body: bytes) -> None:
    from twin.commands.figures import load_steps

    with written("episode.json", body) as p:
        clean(load_steps, p)


@given(fz.json_file(VALIDATION))
def test_critic_validation_table(body: bytes) -> None:
    from policies.validation_file import read_validation

    with written("t/a_delete.json", body) as p:
        clean(read_validation, p)


@given(fz.json_file(PARAMS))
def test_robot_params(body: bytes) -> None:
    from hardware.episode.identify import load_params

    with written("params.json", body) as p:
        clean(load_params, p)


@given(fz.json_file(CALIBRATION))
def test_calibration(body: bytes) -> None:
    from hardware.drivers.calibration import load_calibration

    with written("calibration.json", body) as p:
        clean(load_calibration, p)


def _manifest() -> dict[str, Any]:
    return json.loads((Path(__file__).parent / "data" / "labels_small" / "manifest.json").read_text())


@given(st.data())
def test_labels_manifest(data: st.DataObject) -> None:
    from twin.rl.label_store import MANIFEST, check_manifest

    body = data.draw(fz.json_file(_manifest()))
    with written(f"labels/{MANIFEST}", body) as p:
        clean(lambda q: check_manifest(q.parent), p)


_BLOB: dict[str, Any] = {}


def _shipped_blob() -> dict[str, Any]:
    import torch

    from policies.weights import shipped_weights

    if not _BLOB:
        _BLOB.update(torch.load(shipped_weights("delete"), weights_only=True))
    return _BLOB


@given(data=st.data())
def test_critic_weights_metadata(data: st.DataObject) -> None:
    """Critic weights whose metadata (and format) are mutated; the tensors are the shipped ones."""
    import torch

    from policies.weights import load_critic

    blob = _shipped_blob()
    doc = data.draw(fz.mutated({"format": blob["format"], "metadata": blob["metadata"]}))
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "critic.pt"
        torch.save({**blob, **doc} if isinstance(doc, dict) else doc, p)
        clean(load_critic, p)


# ---- foreign formats ------------------------------------------------------------------------
@given(fz.rtde_csv())
def test_ur_rtde_csv(body: bytes) -> None:
    from hardware.episode.identify import read_rtde_csv

    with written("log.csv", body) as p:
        clean(read_rtde_csv, p)


@given(fz.urdf())
def test_ycb_urdf_mass(body: bytes) -> None:
    from twin.sim.ycb import _urdf_mass

    with written("YcbTee/model.urdf", body) as p:
        clean(_urdf_mass, p)


@given(fz.obj_mesh())
def test_ycb_mesh(body: bytes) -> None:
    """An OBJ mesh read as a YCB object's is (`parse_obj`, then the size limits and the box), or
    as a raw scan before its decomposition (`mesh_for_decomposition`, which stops before CoACD)."""
    from twin.sim.ycb import mesh_for_decomposition, oriented_box, parse_obj

    def read(p: Path) -> None:
        blocks = [v for _, v in parse_obj(p)]
        import numpy as np

        oriented_box(np.vstack(blocks), p)

    with written("YcbBox/textured.obj", body) as p:
        clean(read, p)
        clean(mesh_for_decomposition, p)


# ---- the CLI's options ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def parsers() -> dict[str, argparse.ArgumentParser]:
    from twin.cli import build_parser, commands

    known = commands()
    parser = build_parser(None, known)
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _options(p: argparse.ArgumentParser) -> list[str]:
    return sorted(o for a in p._actions if a.option_strings and a.nargs != 0 and a.dest != "help"
                  for o in a.option_strings if o.startswith("--"))


@given(data=st.data())
def test_cli_options(data: st.DataObject, parsers: dict[str, argparse.ArgumentParser],
                     capsys: pytest.CaptureFixture[str]) -> None:
    """1..3 options of one command with generated values: a clean parse or exit 2 and one line."""
    from twin.cli import build_parser, commands

    name = data.draw(st.sampled_from(sorted(parsers)))
    opts = _options(parsers[name])
    argv = [name]
    for _ in range(data.draw(st.integers(1, 3))):
        argv += [data.draw(st.sampled_from(opts)), data.draw(fz.option_values)]
    parser = build_parser([name], commands())
    capsys.readouterr()
    try:
        parser.parse_args(argv)
    except SystemExit as exc:
        err = capsys.readouterr().err
        assert exc.code == 2, (argv, exc.code, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"clutternav {name}: error: "), (argv, err)

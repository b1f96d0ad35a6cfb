"""Run a wide set of hostile `clutternav` invocations and count those that break the promise.

The promise (README, "Robustness"; HELPERS.md): bad input is one line on stderr naming what was
wrong, exit code 2, nothing left in the output location or changed in the inputs, and no hang.
The invocations are the bad-input table of `tests/test_cli_bad_input.py` (its placeholders
written by `make_fixtures`) plus generated ones: files drawn from the fuzz suite's generators
(`tests/fuzz_inputs.py`; a fixed set per ``--seed``) fed to the command that reads them, and
option values that the argument parser refuses. A generated file that its reader accepts is not
bad input (the command would do real work) and is left out, as is an option list that parses.

    .venv/bin/python scripts/hostile_run.py                  # the count, and every broken case
    .venv/bin/python scripts/hostile_run.py --per-kind 40 --json

Each invocation runs in this process (`twin.cli.main`, as the table's test does) in a fresh
working folder, with ``--timeout`` seconds before it counts as a hang (SIGALRM: a hang inside C
code that never returns to Python would stop the script itself, which then shows as its own
timeout). Exit code 0 when nothing broke the promise, 1 otherwise.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import shutil
import signal
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager, redirect_stderr, redirect_stdout
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MUJOCO_GL", "egl")


@dataclass(frozen=True)
class Case:
    kind: str  # "table" or the generator's name
    argv: list[str]  # with {tmp} and the fixture placeholders
    expect: str = ""  # text the one line must hold (the table's); "" for generated cases

    def args(self, subs: dict[str, str]) -> list[str]:
        """The argv with its placeholders filled (a generated value may hold braces: only {tmp})."""
        if self.kind == "table":
            return [a.format(**subs) for a in self.argv]
        return [a.replace("{tmp}", subs["tmp"]) for a in self.argv]


class Hang(BaseException):
    """An invocation ran past ``--timeout`` (a BaseException: no command catches it)."""


def _listing(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")} if folder.is_dir() else set()


@contextmanager
def _deadline(seconds: float) -> Iterator[None]:
    def hang(*_: Any) -> None:
        raise Hang

    old = signal.signal(signal.SIGALRM, hang)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def check(case: Case, subs: dict[str, str], inputs: list[Path], timeout_s: float) -> str:
    """Run one case; "" when it kept the promise, else what broke it."""
    from twin.cli import main

    with tempfile.TemporaryDirectory(prefix="hostile.") as tmp:
        argv = case.args({**subs, "tmp": tmp})
        before = {str(p): _listing(p) for p in inputs}
        err, out = io.StringIO(), io.StringIO()
        cwd = os.getcwd()
        os.chdir(tmp)
        t0 = time.monotonic()
        try:
            with redirect_stderr(err), redirect_stdout(out), _deadline(timeout_s):
                code: Any = main(argv)
        except Hang:
            return f"no exit within {timeout_s:g} s"
        except BaseException as exc:  # a traceback for the user
            return f"{type(exc).__name__} escaped: {str(exc)[:160]}"
        finally:
            os.chdir(cwd)
        took = time.monotonic() - t0
        lines = err.getvalue().strip().splitlines()
        if code != 2:
            return f"exit code {code} (2 expected) after {took:.1f} s; stderr: {lines[-1][:160] if lines else ''}"
        if len(lines) != 1 or not lines[0].startswith(f"clutternav {argv[0]}: error: "):
            return f"{len(lines)} stderr lines: {' | '.join(lines)[:200]}"
        if case.expect and case.expect.format(**{**subs, "tmp": tmp}) not in lines[0]:
            return f"the line lacks {case.expect!r}: {lines[0][:200]}"
        left = _listing(Path(tmp))
        if left:
            return f"left behind: {sorted(left)[:5]}"
        changed = [p for p in inputs if _listing(p) != before[str(p)]]
        if changed:
            return f"changed an input: {changed[0]}"
    return ""


# ---- generated cases --------------------------------------------------------------------------
def _json_dir(root: Path, files: dict[str, bytes]) -> Path:
    root.mkdir(parents=True)
    for name, body in files.items():
        (root / name).write_bytes(body)
    return root


def _accepted(read: Callable[[Path], Any], path: Path) -> bool:
    """Whether the reader takes ``path`` (then the file is not bad input, and is left out)."""
    from twin.errors import ClutterNavError

    try:
        read(path)
    except (ClutterNavError, OSError):
        return False
    except Exception:  # the reader itself broke: keep the case, the CLI will show it
        return False
    return True


_RUN = ["run", "--robot", "127.0.55.1", "--gripper", "127.0.55.1", "--policy", "random"]


def generated(root: Path, n: int, seed: int, fixtures: dict[str, Path]) -> list[Case]:
    """``n`` files per reader (the fuzz suite's generators) and ``n`` option lists per command
    group, as invocations; those the reader accepts left out."""
    import torch

    from hardware.drivers.calibration import load_calibration
    from hardware.episode.identify import load_params, read_rtde_csv
    from policies.eval_files import load_config, read_records
    from policies.validation_file import read_validation
    from policies.weights import load_critic, shipped_weights
    from tests import fuzz_inputs as fz
    from tests.bad_files import CONFIG, PARAMS, RECORD
    from tests.test_fuzz import CALIBRATION, EPISODE, VALIDATION, _manifest
    from twin.commands.figures import load_steps
    from twin.rl.label_store import check_manifest
    from twin.sim.ycb import _urdf_mass, mesh_for_decomposition

    blob = torch.load(shipped_weights("delete"), weights_only=True)
    good_config, good_trials = json.dumps(CONFIG).encode(), (json.dumps(RECORD) + "\n").encode()
    cases: list[Case] = []

    def add(kind: str, strategy: Any, make: Callable[[Path, Any], tuple[Path, list[str]]],
            read: Callable[[Path], Any]) -> None:
        for k, body in enumerate(fz.collect(strategy, n, seed)):
            path, argv = make(root / kind / str(k), body)
            if not _accepted(read, path):
                cases.append(Case(kind, argv))

    def eval_dir(config: bytes, trials: bytes) -> Callable[[Path, Any], tuple[Path, list[str]]]:
        def make(d: Path, body: bytes) -> tuple[Path, list[str]]:  # the generated file is the one left empty
            folder = _json_dir(d, {"config.json": config or body, "trials.jsonl": trials or body})
            return folder / ("trials.jsonl" if config else "config.json"), ["eval", "--report", str(folder)]
        return make

    def one(name: str, argv: Callable[[Path], list[str]]) -> Callable[[Path, Any], tuple[Path, list[str]]]:
        def make(d: Path, body: bytes) -> tuple[Path, list[str]]:
            path = _json_dir(d, {name: body}) / name
            return path, argv(path)
        return make

    def labels_dir(d: Path, body: bytes) -> tuple[Path, list[str]]:
        shutil.copytree(fixtures["labels"], d)
        (d / "manifest.json").write_bytes(body)
        return d, ["labels", "--inspect", str(d)]

    def weights(d: Path, doc: Any) -> tuple[Path, list[str]]:
        d.mkdir(parents=True)
        torch.save({**blob, **doc} if isinstance(doc, dict) else doc, d / "critic.pt")
        return d / "critic.pt", ["score", "--scenario", "stack", "--weights", str(d / "critic.pt")]

    def ycb(folder: str, file: str, other: dict[str, Path]) -> Callable[[Path, Any], tuple[Path, list[str]]]:
        def make(d: Path, body: bytes) -> tuple[Path, list[str]]:
            obj = d / folder / file
            obj.parent.mkdir(parents=True)
            for name, src in other.items():
                shutil.copy(src, obj.parent / name)
            obj.write_bytes(body)
            top = Path(folder).parts[0]
            short = top.split("_", 1)[1] if top[0].isdigit() else "tee_shape"
            return obj, ["scene", "--scenario", "ycb", "--ycb-dir", str(d), "--objects-list", short, "--objects", "1"]
        return make

    tee = fixtures["lib"] / "YcbTeeShape" / "collision_vhacd.obj"
    add("eval_config", fz.json_file(CONFIG), eval_dir(b"", good_trials), load_config)
    add("eval_trials", fz.jsonl_file(RECORD), eval_dir(good_config, b""), read_records)
    add("episode", fz.json_file(EPISODE), one("episode.json", lambda p: ["figures", str(p), "--out", "{tmp}/f"]),
        load_steps)
    add("critic_table", fz.json_file(VALIDATION), one("a_delete.json", lambda p: ["critic-eval", "--table",
                                                                                  str(p.parent)]), read_validation)
    add("robot_params", fz.json_file(PARAMS), one("params.json", lambda p: [*_RUN, "--camera", "twin", "--dry-run",
                                                                            "--robot-params", str(p)]), load_params)
    add("calibration", fz.json_file(CALIBRATION), one("cal.json", lambda p: [*_RUN, "--camera", "realsense",
                                                                             "--calibration", str(p)]),
        load_calibration)
    add("labels_manifest", fz.json_file(_manifest()), labels_dir, lambda p: check_manifest(p))
    add("critic_weights", fz.mutated({"format": blob["format"], "metadata": blob["metadata"]}), weights, load_critic)
    add("rtde_csv", fz.rtde_csv(), one("log.csv", lambda p: ["replay", str(p)]), read_rtde_csv)
    add("ycb_urdf", fz.urdf(), ycb("YcbTeeShape", "model.urdf", {"collision_vhacd.obj": tee}), _urdf_mass)
    add("ycb_mesh", fz.obj_mesh(), ycb("090_gen/google_16k", "textured.obj", {}), mesh_for_decomposition)
    cases += option_cases(n, seed)
    return cases


def option_cases(n: int, seed: int) -> list[Case]:
    """Per command, ``n`` lists of 1..3 options with generated values that its parser refuses."""
    import argparse as ap

    from hypothesis import strategies as st

    from tests import fuzz_inputs as fz
    from twin.cli import build_parser, commands

    parser = build_parser(None, commands())
    sub = next(a for a in parser._actions if isinstance(a, ap._SubParsersAction))
    out = []
    for name, p in sorted(sub.choices.items()):
        opts = sorted(o for a in p._actions if a.option_strings and a.nargs != 0 and a.dest != "help"
                      for o in a.option_strings if o.startswith("--"))
        pairs = st.lists(st.tuples(st.sampled_from(opts), fz.option_values), min_size=1, max_size=3)
        for pick in fz.collect(pairs, n, seed):
            argv = [name, *(x for pair in pick for x in pair)]
            with redirect_stderr(io.StringIO()):
                try:
                    p.parse_args(argv[1:])
                except SystemExit:
                    out.append(Case(f"options:{name}", argv))
    return out


def table_cases() -> list[Case]:
    from tests.test_cli_bad_input import CASES

    return [Case("table", argv, expect) for argv, expect in CASES]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-kind", type=int, default=12, help="generated files per reader and option lists per "
                    "command (default 12)")
    ap.add_argument("--seed", type=int, default=0, help="which fixed set of generated cases (default 0)")
    ap.add_argument("--timeout", type=float, default=60.0, help="seconds before an invocation counts as a hang")
    ap.add_argument("--no-table", action="store_true", help="generated cases only")
    ap.add_argument("--json", action="store_true", help="print the counts and the broken cases as JSON")
    a = ap.parse_args(argv)
    os.environ.pop("CLUTTERNAV_YCB_DIR", None)
    from tests.test_cli_bad_input import make_fixtures
    from twin.stdout import print_record, print_text

    with tempfile.TemporaryDirectory(prefix="hostile-inputs.") as root_s:
        root = Path(root_s)
        (root / "fixtures").mkdir()
        fixtures = make_fixtures(root / "fixtures")
        cases = ([] if a.no_table else table_cases()) + generated(root / "generated", a.per_kind, a.seed, fixtures)
        subs = {k: str(v) for k, v in fixtures.items()}
        inputs = [root]
        broken: list[dict[str, Any]] = []
        t0 = time.monotonic()
        for k, case in enumerate(cases, 1):
            why = check(case, subs, inputs, a.timeout)
            if why:
                broken.append({"kind": case.kind, "argv": case.argv, "why": why})
            if not a.json and k % 50 == 0:
                print(f"  {k}/{len(cases)} run, {len(broken)} broken", file=sys.stderr)
        took = time.monotonic() - t0
    kinds = Counter(c.kind.split(":")[0] for c in cases)
    record = {"invocations": len(cases), "broken": len(broken), "by_kind": dict(sorted(kinds.items())),
              "per_kind": a.per_kind, "seed": a.seed, "seconds": round(took, 1), "broken_cases": broken}
    if a.json:
        print_record(record)
    else:
        for b in broken:
            print_text(f"BROKEN [{b['kind']}] clutternav {' '.join(b['argv'])[:160]}\n    {b['why']}\n")
        print_text(f"{len(broken)} of {len(cases)} hostile invocations broke the promise "
                   f"({', '.join(f'{k} {v}' for k, v in sorted(kinds.items()))}; {took:.0f} s)\n")
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())

"""Standard output that fails (`twin.stdout`), with a real closed pipe and a real /dev/full.

The command is ``critic-eval --table results/critic`` (reads the committed validation files,
writes nothing): its ``--json`` record and its human-readable table both go to stdout.

* a pipe whose reader closed before the command wrote: exit code 0 and nothing on stderr, as
  Unix tools do (``… | head -1``);
* stdout on ``/dev/full`` (ENOSPC on every write): exit code 2 and one stderr line saying the
  record could not be written and that the files already written are complete;
* the benchmarks' records (`twin.stdout.print_record`) follow the same rules.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ARGS = [sys.executable, "-m", "twin.cli", "critic-eval", "--table", str(ROOT / "results" / "critic")]


def _run(extra: list[str], stdout: int) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*ARGS, *extra], stdout=stdout, stderr=subprocess.PIPE, text=True, timeout=120,
                          cwd=ROOT, env={**os.environ, "MUJOCO_GL": "egl"})


@pytest.mark.parametrize("extra", [["--json"], []], ids=["json record", "human table"])
def test_a_closed_pipe_exits_quietly_with_0(extra):
    r, w = os.pipe()
    os.close(r)  # the reader is gone before the command writes a byte
    try:
        proc = _run(extra, w)
    finally:
        os.close(w)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full (Linux)")
@pytest.mark.parametrize("extra", [["--json"], []], ids=["json record", "human table"])
def test_a_full_device_is_one_line_and_exit_2(extra):
    with open("/dev/full", "w") as full:
        proc = _run(extra, full.fileno())
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1, proc.stderr
    assert lines[0] == ("clutternav critic-eval: error: cannot write the result record to stdout: no space left "
                        "on the device (the files already written are complete)")


def test_the_record_reaches_an_open_pipe_whole():
    import json

    proc = _run(["--json"], subprocess.PIPE)
    assert proc.returncode == 0, proc.stderr
    assert len(json.loads(proc.stdout)["files"]) == len(list((ROOT / "results" / "critic").glob("*.json")))


SCRIPT = "from twin.stdout import print_record; print_record({'ratio': 1.5})"  # as a benchmark ends


def test_a_benchmark_record_follows_the_same_rules():
    r, w = os.pipe()
    os.close(r)
    try:
        closed = subprocess.run([sys.executable, "-c", SCRIPT], stdout=w, stderr=subprocess.PIPE, text=True,
                                timeout=60, cwd=ROOT)
    finally:
        os.close(w)
    assert (closed.returncode, closed.stderr) == (0, "")
    if Path("/dev/full").exists():
        with open("/dev/full", "w") as full:
            proc = subprocess.run([sys.executable, "-c", SCRIPT], stdout=full, stderr=subprocess.PIPE, text=True,
                                  timeout=60, cwd=ROOT)
        assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
        assert "no space left on the device" in proc.stderr

"""Start-up: Ctrl-C while the command's modules are still being imported, and a malformed
environment (`twin.environ`), each end in one stderr line with no traceback.

* a real SIGINT sent while the child is loading MuJoCo (seen in ``/proc/<pid>/maps``): exit 130,
  ``clutternav score: interrupted``;
* a KeyboardInterrupt raised where the command list is read and where a command module is
  imported (the places outside the command's own run): exit 130, one line;
* ``MUJOCO_GL=bogus`` and a malformed ``CLUTTERNAV_MIN_FREE_BYTES``: exit 2, one line naming the
  variable and what is allowed, before any work.
"""

from __future__ import annotations

import importlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import twin.cli as cli


def _one_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.slow  # a race against the imports: on an oversubscribed machine the signal can land late
@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="needs /proc (Linux)")
def test_a_real_ctrl_c_while_importing_is_one_line_and_130():
    proc = subprocess.Popen([sys.executable, "-m", "twin.cli", "score", "--scenario", "stack"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "MUJOCO_GL": "egl"})
    maps = Path(f"/proc/{proc.pid}/maps")
    t_end = time.monotonic() + 120
    while time.monotonic() < t_end and proc.poll() is None:
        try:
            if "mujoco" in maps.read_text():  # the command's imports are under way
                break
        except OSError:
            pass
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["clutternav score: interrupted"], err


def _interrupt(*args, **kwargs):
    raise KeyboardInterrupt


def test_ctrl_c_while_reading_the_commands_is_one_line(monkeypatch, capsys):
    monkeypatch.setattr(cli, "commands", _interrupt)
    assert cli.main(["score", "--scenario", "stack"]) == 130
    assert _one_line(capsys) == "clutternav: interrupted"


def test_ctrl_c_while_importing_the_command_module_is_one_line(monkeypatch, capsys):
    real = importlib.import_module

    def import_module(name: str, package: str | None = None):
        if name == "policies.commands.score":
            raise KeyboardInterrupt
        return real(name, package)

    monkeypatch.setattr(cli.importlib, "import_module", import_module)
    assert cli.main(["score", "--scenario", "stack"]) == 130
    assert _one_line(capsys) == "clutternav score: interrupted"


@pytest.mark.parametrize("name, value, names", [
    ("MUJOCO_GL", "bogus", "MUJOCO_GL='bogus' names no OpenGL back-end; allowed: egl, osmesa, glfw"),
    ("CLUTTERNAV_MIN_FREE_BYTES", "abc", "CLUTTERNAV_MIN_FREE_BYTES must be a non-negative integer of bytes"),
    ("CLUTTERNAV_MIN_FREE_BYTES", "-5", "got '-5'"),
    ("CLUTTERNAV_MIN_FREE_BYTES", "1e6", "got '1e6'"),
])
def test_a_malformed_environment_is_one_line_and_exit_2(name, value, names, monkeypatch, capsys, tmp_path):
    monkeypatch.setenv(name, value)
    monkeypatch.chdir(tmp_path)
    assert cli.main(["scene", "--scenario", "stack", "--rrd", str(tmp_path / "s.rrd")]) == 2
    line = _one_line(capsys)
    assert line.startswith("clutternav scene: error: environment variable ") and names in line, line
    assert list(tmp_path.iterdir()) == []

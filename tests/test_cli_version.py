"""``clutternav --version``: the installed distribution's version on stdout, exit code 0, with
no command module imported (fast); ``--help`` lists it."""

from __future__ import annotations

import subprocess
import sys
from importlib.metadata import version

from twin.cli import DIST, main


def test_version_prints_the_installed_version_and_exits_0(capsys):
    assert main(["--version"]) == 0
    out, err = capsys.readouterr()
    assert out == f"clutternav {version(DIST)}\n" and err == ""


def test_version_imports_no_command_and_help_lists_it():
    code = ("import sys; from twin.cli import main; rc = main(['--version']); "
            "print(sorted(m for m in sys.modules if m.startswith(('policies', 'hardware', 'torch', 'mujoco'))))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[-1] == "[]"
    helped = subprocess.run([sys.executable, "-m", "twin.cli", "--help"], capture_output=True, text=True, timeout=120)
    assert "--version" in helped.stdout

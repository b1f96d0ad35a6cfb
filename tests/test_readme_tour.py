"""The README's five-minute tour runs and prints what the README says it prints.

Every ``$ command`` of a ``console`` block in the README's tour is run (``clutternav`` as
``python -m twin.cli``, ``python`` as this interpreter, from the repository) and the lines the
README shows under it are looked for in what it printed: a line ``…`` alone stands for lines left
out, a ``…`` inside a line for a value left out (timings), and the shown lines must appear in that
order. The demo runs in full only in the slow test (about a minute); the default suite runs it for
one step and checks the lines the README shows before the first ``…``. The headline table is what
``scripts/results_table.py`` prints for the folders the README names.
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
ELLIPSIS = "…"


def tour() -> list[tuple[str, list[str]]]:
    """(command, shown output lines) of every ``$`` line in the README's ``console`` blocks."""
    text = README.read_text(encoding="utf-8")
    out = []
    for block in re.findall(r"```console\n(.*?)```", text, flags=re.S):
        for chunk in re.split(r"^\$ ", block, flags=re.M)[1:]:
            command, *shown = chunk.rstrip("\n").split("\n")
            out.append((command.split("  #")[0].strip(), shown))
    return out


def argv(command: str) -> list[str]:
    words = shlex.split(command)
    head = {"clutternav": [sys.executable, "-m", "twin.cli"], "python": [sys.executable]}[words[0]]
    return head + words[1:]


def run(command: str, extra: tuple[str, ...] = (), cwd: Path = ROOT, timeout: float = 300) -> str:
    proc = subprocess.run(argv(command) + list(extra), cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{command}: exit {proc.returncode}\n{proc.stderr[-2000:]}"
    return proc.stdout


def line_matches(shown: str, printed: str) -> bool:
    """``shown`` (with ``…`` for a left-out value) matches the printed line: its pieces in order."""
    pos = 0
    pieces = shown.split(ELLIPSIS)
    if not printed.startswith(pieces[0]):
        return False
    for piece in pieces:
        at = printed.find(piece, pos)
        if at < 0:
            return False
        pos = at + len(piece)
    return pieces[-1] == "" or printed.endswith(pieces[-1])


def missing(shown: list[str], printed: str) -> list[str]:
    """The shown lines not found, in order, among the printed lines (``…`` lines skipped)."""
    lines = printed.splitlines()
    k, lost = 0, []
    for want in shown:
        if want.strip() == ELLIPSIS:
            continue
        at = next((i for i in range(k, len(lines)) if line_matches(want, lines[i])), None)
        if at is None:
            lost.append(want)
        else:
            k = at + 1
    return lost


def test_the_tour_is_found():
    commands = [c for c, _ in tour()]
    assert commands[0] == "clutternav demo", commands
    assert len(commands) >= 6 and all(shown for c, shown in tour() if not c.startswith("python")), tour()


@pytest.mark.parametrize("command,shown", [t for t in tour() if t[0] != "clutternav demo" and t[1]],
                         ids=lambda v: v if isinstance(v, str) else "")
def test_a_tour_command_prints_what_the_readme_shows(command, shown):
    printed = run(command)
    assert not missing(shown, printed), f"{command} printed:\n{printed}"


def test_the_demo_starts_as_the_readme_shows(tmp_path):
    shown = dict(tour())["clutternav demo"]
    first = shown[: shown.index(ELLIPSIS)]
    printed = run("clutternav demo", ("--max-steps", "1", "--rrd", str(tmp_path / "demo.rrd")))
    assert not missing(first, printed), printed


@pytest.mark.slow
def test_the_whole_demo_prints_what_the_readme_shows(tmp_path):
    printed = run("clutternav demo", cwd=tmp_path, timeout=900)
    assert not missing(dict(tour())["clutternav demo"], printed), printed


def test_the_readme_headline_table_is_what_its_command_prints():
    text = README.read_text(encoding="utf-8")
    section = text.split("## Headline result", 1)[1].split("\n## ", 1)[0]
    command = re.search(r"^\$ (python scripts/results_table\.py .*)$", section, flags=re.M)
    assert command, section
    rows = [line for line in section.splitlines() if line.startswith("| ")]
    assert len(rows) >= 5, section
    printed = run(command.group(1)).splitlines()
    assert [r for r in rows if r not in printed] == []
    for folder in re.findall(r"results/\w+", command.group(1)):
        assert f"`{folder}`" in section  # the README names the folders its numbers come from


def test_a_shown_line_must_match_in_order():
    assert line_matches("took … s", "took 3.2 s") and not line_matches("took … s", "took 3.2 ms!")
    assert missing(["a", ELLIPSIS, "c"], "a\nb\nc") == []
    assert missing(["c", "a"], "a\nb\nc") == ["a"]

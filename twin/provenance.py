"""Which code made a file: the checkout's git commit, recorded in weights, labels and datasets."""

from __future__ import annotations

import subprocess
from pathlib import Path


def code_commit() -> str:
    """The git commit of this checkout (``+dirty`` with uncommitted changes), ``unknown`` outside git."""
    root = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("+dirty" if dirty else "")

"""Output files: validate paths up front, write to a temporary file and rename (never a
half-written result)."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from twin.errors import UsageError


def check_writable(path: str | os.PathLike[str], suffix: str | None = None) -> Path:
    """Fail early (UsageError) when ``path`` cannot be written: missing parent folder, a folder
    in its place, no permission, or the wrong extension."""
    p = Path(path)
    if suffix is not None and p.suffix != suffix:
        raise UsageError(f"output file {p} must end in {suffix}")
    if p.is_dir():
        raise UsageError(f"output path {p} is a folder, expected a file")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise UsageError(f"cannot write {p}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise UsageError(f"cannot write {p}: folder {parent} is not writable")
    return p


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only if the block
    succeeds, delete it otherwise."""
    p = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent if str(p.parent) else ".")
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json(path: str | os.PathLike[str], data: Any) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2) + "\n")

"""Output files: validate paths up front, write to a temporary file and rename (never a
half-written result), and a set of files all-or-nothing.

* `check_writable` / `check_out_dir` — before any work: the folder exists (a file in its place
  is named as such), can be written (tried with a probe file, which also catches read-only
  mounts), has room, and the names fit the file system (with room for the temporary suffix).
* `atomic_path` — a temporary file beside the target, renamed onto it when the block succeeds,
  deleted otherwise (also on Ctrl-C / SIGTERM and on a full disk: `UsageError` naming the file).
  Files get the usual mode (0666 minus the umask), not `mkstemp`'s 0600.
* `atomic_files` — a staging folder for a result set; every file is moved into place only
  when all of them were written.
"""

from __future__ import annotations

import errno
import json
import os
import re
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from twin.errors import UsageError

# An output folder with less room than this is reported before the work ($CLUTTERNAV_MIN_FREE_BYTES).
MIN_FREE_BYTES = 1 << 20
MIN_FREE_ENV = "CLUTTERNAV_MIN_FREE_BYTES"
TEMP_EXTRA = 16  # bytes a temporary name adds to the target's (".name.XXXXXXXX.tmp")


def min_free_bytes() -> int:
    """The room an output folder must have: ``$CLUTTERNAV_MIN_FREE_BYTES`` (a non-negative
    integer of bytes; 0 turns the check off) or `MIN_FREE_BYTES`; `UsageError` when malformed."""
    text = os.environ.get(MIN_FREE_ENV)
    if text is None:
        return MIN_FREE_BYTES
    try:
        value = int(text.strip())
    except ValueError:
        value = -1
    if value < 0:
        raise UsageError(f"environment variable {MIN_FREE_ENV} must be a non-negative integer of bytes "
                         f"(0: no check), got {text[:40]!r}")
    return value


def _label(what: str | None) -> str:
    return f"{what} " if what else ""


def _exists(p: Path) -> bool:
    try:
        os.stat(p)
    except OSError:  # missing, or a name too long to look up
        return False
    return True


def _first_existing(p: Path) -> Path:
    for q in (p, *p.parents):
        if _exists(q):
            return q
    return Path(".")


def _check_names(new: list[str], full: Path, base: Path, what: str | None, extra: int) -> None:
    """The names in ``new`` (components still to be created; ``extra`` bytes are added to the
    last one by a temporary suffix) fit NAME_MAX, and ``full`` fits PATH_MAX."""
    try:
        name_max = os.pathconf(base, "PC_NAME_MAX")
        path_max = os.pathconf(base, "PC_PATH_MAX")
    except (OSError, ValueError):
        name_max, path_max = 255, 4096
    for k, part in enumerate(new):
        room = name_max - (extra if k == len(new) - 1 else 0)
        n = len(os.fsencode(part))
        if n > room:
            raise UsageError(f"{_label(what)}{str(full)[:60]}…: the name {part[:24]}… is {n} bytes long; at "
                             f"most {room} bytes allowed here")
    n = len(os.fsencode(str(full.absolute())))
    if n + extra > path_max:
        raise UsageError(f"{_label(what)}{str(full)[:60]}…: the path is {n} bytes long; at most "
                         f"{path_max - extra} allowed")


def _probe(folder: Path, target: Path, what: str | None, min_free: int | None) -> None:
    """``folder`` (which exists) takes a new file and has ``min_free`` bytes of room (default:
    `min_free_bytes`)."""
    min_free = min_free_bytes() if min_free is None else min_free
    if not os.access(folder, os.W_OK | os.X_OK):
        raise UsageError(f"{_label(what)}cannot write {target}: folder {folder} is not writable")
    try:
        fd, probe = tempfile.mkstemp(prefix=".clutternav-probe.", dir=folder)
    except OSError as exc:
        raise UsageError(f"{_label(what)}cannot write {target}: folder {folder} is not writable "
                         f"({exc.strerror})") from None
    os.close(fd)
    os.unlink(probe)
    st = os.statvfs(folder)
    free = st.f_bavail * st.f_frsize
    if free < min_free:
        raise UsageError(f"{_label(what)}cannot write {target}: no space left in {folder} ({free} bytes "
                         f"free, at least {min_free} needed)")


def check_writable(path: str | os.PathLike[str], suffix: str | None = None, *, what: str | None = None,
                   min_free: int | None = None) -> Path:
    """Fail early (UsageError) when the file ``path`` cannot be written: missing parent folder
    (or a file in its place), a folder in its place, no permission, a read-only or full file
    system, a name too long, or the wrong extension. ``what`` (e.g. ``"--rrd"``) starts the
    message."""
    if not str(path).strip():
        raise UsageError(f"{_label(what)}output path is empty")
    p = Path(path)
    if suffix is not None and p.suffix != suffix:
        raise UsageError(f"{_label(what)}output file {p} must end in {suffix}")
    parent = p.parent if str(p.parent) else Path(".")
    _check_names([p.name], p, _first_existing(parent), what, TEMP_EXTRA)
    if p.is_dir():
        raise UsageError(f"{_label(what)}output path {p} is a folder, expected a file")
    if not parent.is_dir():
        existing = _first_existing(parent)
        if _exists(existing) and not existing.is_dir():
            raise UsageError(f"{_label(what)}cannot write {p}: {existing} is a file, not a folder")
        raise UsageError(f"{_label(what)}cannot write {p}: folder {parent} does not exist")
    _probe(parent, p, what, min_free)
    return p


def output_file(path: str | os.PathLike[str], suffix: str | None = None, *, what: str | None = None) -> Path:
    """A file to write whose folder is created when missing (``runs/demo.rrd`` on a fresh
    checkout): every check of `check_out_dir` on the folder and of `check_writable` on the file
    runs first, so bad input still fails before anything is created.

    :param path: the output file; ``suffix`` its required extension; ``what`` starts messages.
    """
    p = Path(path)
    if suffix is not None and p.suffix != suffix:
        raise UsageError(f"{_label(what)}output file {p} must end in {suffix}")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        existing = _first_existing(parent)
        if _exists(existing) and not existing.is_dir():
            raise UsageError(f"{_label(what)}cannot write {p}: {existing} is a file, not a folder")
        check_out_dir(parent, what=what)  # read-only, full, names too long: before mkdir
        parent.mkdir(parents=True, exist_ok=True)
    return check_writable(p, suffix, what=what)


def check_out_dir(path: str | os.PathLike[str], *, what: str | None = "--out",
                  min_free: int | None = None, new: bool = False) -> Path:
    """Fail early (UsageError) when ``path`` cannot serve as an output folder: a file in its
    place (or in place of a parent), not writable, read-only or full, names too long; with
    ``new``, any existing path (a dataset is written whole into a new folder, never into one).
    The folder itself need not exist (it is created later)."""
    if not str(path).strip():
        raise UsageError(f"{_label(what)}output folder is empty")
    p = Path(path)
    if new and _exists(p):
        raise UsageError(f"{what or 'output folder'} {p} exists; give a new folder (nothing is written into an "
                         "existing one)")
    existing = _first_existing(p)
    if _exists(existing) and not existing.is_dir():
        if existing == p:
            raise UsageError(f"{_label(what)}{p} is a file, expected a folder")
        raise UsageError(f"{_label(what)}cannot create {p}: {existing} is a file, not a folder")
    _check_names(list(p.absolute().parts[len(existing.absolute().parts):]), p, existing, what, 0)
    _probe(existing, p, what, min_free)
    return p


def check_dir(path: str | os.PathLike[str], what: str) -> Path:
    """An input folder that must exist: says "does not exist" or "is a file" as the case is."""
    p = Path(path).expanduser()
    if p.is_dir():
        return p
    if p.exists():
        raise UsageError(f"{what} {p} is a file, expected a folder")
    raise UsageError(f"{what} {p} does not exist")


def check_file(path: str | os.PathLike[str], what: str) -> Path:
    """An input file that must exist: says "does not exist" or "is a folder" as the case is."""
    p = Path(path).expanduser()
    if p.is_file():
        return p
    if p.is_dir():
        raise UsageError(f"{what} {p} is a folder, expected a file")
    raise UsageError(f"{what} {p} does not exist")


def _umask() -> int:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _temp_beside(p: Path) -> Path:
    """A new, empty temporary file in ``p``'s folder (the write layer's one entry point)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name[:200]}.", suffix=".tmp", dir=p.parent if str(p.parent) else ".")
    os.close(fd)
    return Path(tmp)


def write_error(p: Path, exc: OSError) -> UsageError:
    """The one line for a failed write of ``p``. Libraries that raise `OSError` without an errno
    (pyarrow: ``... Detail: [errno 28] No space left on device``) are read from their message."""
    code = exc.errno
    if code is None:
        found = re.search(r"\[errno (\d+)\]", str(exc))
        code = int(found.group(1)) if found else None
    reason = exc.strerror or str(exc)
    if code in (errno.ENOSPC, errno.EDQUOT):
        reason = "no space left on the device"
    return UsageError(f"cannot write {p}: {reason}")




@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only if the block
    succeeds, delete it otherwise. A write error (full disk, ...) becomes a `UsageError`."""
    p = Path(path)
    try:
        tmp = _temp_beside(p)
    except OSError as exc:
        raise write_error(p, exc) from None
    try:
        yield tmp
        if tmp.is_symlink():  # an injected writer (tests): nothing to chmod
            raise OSError(errno.EINVAL, "temporary file is not a regular file")
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, p)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise write_error(p, exc) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_json(path: str | os.PathLike[str], data: Any) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2) + "\n")


@contextmanager
def atomic_files(folder: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a staging folder inside ``folder``: write a result set there; when the block
    succeeds every file is moved onto ``folder/<name>``, else the staging folder is removed
    and ``folder`` keeps what it had (an earlier result set stays whole)."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    try:
        stage = Path(tempfile.mkdtemp(prefix=".staging.", suffix=".tmp", dir=out))
    except OSError as exc:
        raise write_error(out, exc) from None
    try:
        yield stage
        for f in sorted(stage.iterdir()):
            os.replace(f, out / f.name)
    except OSError as exc:
        raise write_error(out, exc) from None
    finally:
        shutil.rmtree(stage, ignore_errors=True)


_WEDGED: list[tuple[str, object]] = []  # writers that cannot be stopped, kept alive (see `mark_wedged`)


def mark_wedged(what: str, keep: object = None) -> None:
    """Record that a library's writer (Rerun's file sink on a full disk) is stuck for good:
    its temporary file is gone, but dropping ``keep`` (its stream; held here so that no
    finaliser runs) or the interpreter's exit would block. The CLI then ends the process
    with `os._exit` after its one line (`exit_now_if_wedged`)."""
    _WEDGED.append((what, keep))


def exit_now_if_wedged(code: int) -> None:
    import sys

    if _WEDGED:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)

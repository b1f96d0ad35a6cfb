"""`clutternav` command line: wires the packages together; the logic lives in the modules.

Sub-commands are discovered, not listed here: every installed package may register modules
under the entry-point group ``clutternav.commands`` (``name = "package.module"`` in its
``[project.entry-points."clutternav.commands"]``), so `twin` knows nothing of the packages built
on it. A command module has ``add_args(parser)`` (its docstring's first line is the help) and
``run(args)``, imported only when that command runs (so `clutternav scene` never imports
torch). ``run`` takes the parsed `argparse.Namespace` and returns a JSON-able dict (printed with
``--json``) or None. Bad values are refused by the argument types of `twin.args` while parsing.
Exit codes are decided here and only here (`EXIT_CODES`): every kind of the library's error
family (`twin.errors`: a bad argument, a rejected motion, a protocol or link failure, a data or
format error, a hardware fault — all `ClutterNavError`) and `OSError` (a file, a folder or a peer
that failed) become one line on stderr and exit code 2. SIGINT and SIGTERM end a command the same
way (temporary files removed on the way out): one line, exit code 130. The ``--json`` record is
printed by `twin.stdout.write_record`: a closed pipe ends the command quietly with exit code 0,
a full device is one line and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
from importlib.metadata import distributions
from typing import Any

from twin import stdout
from twin.args import OneLineParser
from twin.errors import ClutterNavError, DataError, LinkError, MotionRejected, UsageError

GROUP = "clutternav.commands"  # the entry-point group sub-commands register under
# Exit code of each error kind (the most specific class first); anything else is a bug (traceback).
EXIT_CODES: tuple[tuple[type[BaseException], int], ...] = (
    (UsageError, 2), (MotionRejected, 2), (LinkError, 2), (DataError, 2), (ClutterNavError, 2), (OSError, 2),
    (KeyboardInterrupt, 130))


def exit_code(exc: BaseException) -> int:
    """The exit code `EXIT_CODES` gives ``exc`` (1 for an error outside the family)."""
    return next((code for kind, code in EXIT_CODES if isinstance(exc, kind)), 1)


DIST = "clutternav-twin"  # the distribution whose version `--version` prints


def version() -> str:
    """``clutternav <version>`` of the installed distribution (``unknown`` when it is not installed)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return f"clutternav {dist_version(DIST)}"
    except PackageNotFoundError:
        return "clutternav (version unknown: the project is not installed; pip install -e .)"


def commands() -> dict[str, str]:
    """Registered sub-commands, ``name -> module``, sorted by name. Every installed distribution
    is asked (not only the first of each name on ``sys.path``: a stale ``*.egg-info`` in the
    working directory must not hide the installed project's commands)."""
    found: dict[str, str] = {}
    for dist in distributions():
        for ep in dist.entry_points:
            if ep.group == GROUP:
                found.setdefault(ep.name, ep.value)
    return dict(sorted(found.items()))


def build_parser(names: list[str] | None = None, registered: dict[str, str] | None = None
                 ) -> argparse.ArgumentParser:
    """The parser of ``names`` (default: every registered command); ``registered`` as `commands`
    returns it (read again when not given)."""
    parser = OneLineParser(prog="clutternav", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=version())
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    registered = commands() if registered is None else registered
    if not registered:
        raise UsageError(f"no sub-commands are registered under {GROUP!r}: install the project "
                         "(pip install -e .) so its entry points exist")
    for name in names or list(registered):
        module_name = registered[name]
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name and module_name.startswith(exc.name):
                continue  # the command's package is not installed (optional extras)
            raise
        add_args = module.add_args
        p = sub.add_parser(name, help=(add_args.__doc__ or "").strip().splitlines()[0])
        add_args(p)
        p.set_defaults(_run=module.run)
    return parser


def _terminate_as_interrupt() -> Any:
    """SIGTERM (what ``timeout`` and schedulers send) ends a command like Ctrl-C: temporary files
    are cleaned and logs closed on the way out. Only in the main thread; returns the old handler."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None

    def raise_interrupt(signum: int, frame: Any) -> None:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # one is enough: the clean-up is not cut short
        raise KeyboardInterrupt

    return signal.signal(signal.SIGTERM, raise_interrupt)


def _os_error(exc: OSError) -> str:
    """One line for an `OSError` that reached the top: the file or peer, and what happened."""
    what = exc.strerror or str(exc) or type(exc).__name__
    if exc.filename is not None:
        return f"{exc.filename}: {what}"
    return " ".join(what.split())


def _quiet_libraries() -> None:
    """Library chatter is not part of the one-line promise: Rerun's Rust log (unless RUST_LOG
    is set) and pymodbus' logger (its errors reach us as exceptions)."""
    import logging

    os.environ.setdefault("RUST_LOG", "off")
    logging.getLogger("pymodbus").setLevel(logging.CRITICAL)


def main(argv: list[str] | None = None) -> int:
    with stdout.guarded():  # every print: a closed pipe exits 0 quietly, a full device is one line
        try:
            code = _main(argv)
        except KeyboardInterrupt:  # the few lines outside _main's own handler (its set-up and clean-up)
            print("clutternav: interrupted", file=sys.stderr)
            code = 130
    from twin.io import exit_now_if_wedged

    exit_now_if_wedged(code)  # a writer a full disk stopped (Rerun) would hang the exit: end now
    return code


def _main(argv: list[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv == ["--version"]:  # fast: no command module imported
        print(version())
        return 0
    os.environ.setdefault("MUJOCO_GL", "egl")
    command, previous = "clutternav", None
    try:  # from the first import on: Ctrl-C, SIGTERM and a bad environment end in one line
        previous = _terminate_as_interrupt()  # before the (slow) imports: SIGTERM is Ctrl-C from now on
        known = commands()
        command = argv[0] if argv and argv[0] in known else "clutternav"
        from twin.environ import check_environment

        check_environment()  # MUJOCO_GL, CLUTTERNAV_MIN_FREE_BYTES: before anything imports MuJoCo
        _quiet_libraries()
        # Build only the requested sub-command's parser when it is known (fast start-up).
        names = [argv[0]] if argv and argv[0] in known else None
        parser = build_parser(names, known)
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # argparse exits 2 on bad usage already (one line: OneLineParser)
            return int(exc.code or 0)
        result = args._run(args)
        if getattr(args, "json", False) and result is not None:
            stdout.write_record(result)  # a closed pipe: StdoutClosed; a full device: UsageError
        stdout.flush()  # the human-readable output too, under the same rules
    except stdout.StdoutClosed:
        return 0  # the reader went away after the work was done: quiet, as Unix tools are
    except (ClutterNavError, OSError) as exc:  # LinkError is both: the family's message, on one line
        text = " ".join(str(exc).split()) if isinstance(exc, ClutterNavError) else _os_error(exc)
        print(f"{_label(command)}: error: {text}", file=sys.stderr)
        _flush_or_silence()
        return exit_code(exc)
    except KeyboardInterrupt as exc:
        print(f"{_label(command)}: interrupted", file=sys.stderr)
        return exit_code(exc)
    except ImportError as exc:  # Ctrl-C inside a C extension's initialisation arrives as an ImportError
        if not _interrupted(exc):
            raise
        print(f"{_label(command)}: interrupted", file=sys.stderr)
        return exit_code(KeyboardInterrupt())
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return 0


def _label(command: str) -> str:
    """``clutternav <command>`` starting the one line (``clutternav`` before a command is known)."""
    return "clutternav" if command == "clutternav" else f"clutternav {command}"


def _interrupted(exc: BaseException) -> bool:
    """Whether ``exc`` was caused by a KeyboardInterrupt (the chain of causes and contexts)."""
    seen: set[int] = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, KeyboardInterrupt):
            return True
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return False


def _flush_or_silence() -> None:
    """A stdout that cannot take what is buffered (a full device) goes to /dev/null, so that the
    exit's flush adds no second line."""
    try:
        sys.stdout.flush()
    except (OSError, ClutterNavError, stdout.StdoutClosed):  # raw, or as the guard reports it
        stdout.silence()


if __name__ == "__main__":
    raise SystemExit(main())

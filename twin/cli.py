"""`clutternav` command line: wires the packages together; the logic lives in the modules.

Each sub-command is registered in `COMMANDS` as ``name -> "module:function"``; the module is
imported only when that command runs (so `clutternav scene` never imports torch). A command
function takes the parsed `argparse.Namespace` and returns a JSON-able dict (printed with
``--json``) or None. Bad values are refused by the argument types of `twin.args` while parsing;
`UsageError` and `OSError` (a file, a folder or a peer that failed) become one line on stderr and
exit code 2. SIGINT and SIGTERM end a command the same way (temporary files removed on the way
out): one line, exit code 130.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import signal
import sys
from collections.abc import Callable
from typing import Any

from twin.args import OneLineParser
from twin.errors import UsageError

COMMANDS: dict[str, tuple[str, str]] = {
    # name: (module:function that adds arguments, module:function that runs). A command whose
    # module is missing (optional extras not installed) is simply not offered.
    "scene": ("twin.commands.scene:add_args", "twin.commands.scene:run"),
    "remove": ("twin.commands.remove:add_args", "twin.commands.remove:run"),
    "perceive": ("twin.commands.perceive:add_args", "twin.commands.perceive:run"),
    "train": ("policies.commands.train:add_args", "policies.commands.train:run"),
    "critic-eval": ("policies.commands.critic_eval:add_args", "policies.commands.critic_eval:run"),
    "score": ("policies.commands.score:add_args", "policies.commands.score:run"),
    "eval": ("policies.commands.evaluate:add_args", "policies.commands.evaluate:run"),
    "demo": ("policies.commands.demo:add_args", "policies.commands.demo:run"),
    "emulate": ("hardware.commands.emulate:add_args", "hardware.commands.emulate:run"),
    "run": ("hardware.commands.run:add_args", "hardware.commands.run:run"),
    "replay": ("hardware.commands.replay:add_args", "hardware.commands.replay:run"),
    "bench": ("twin.commands.bench:add_args", "twin.commands.bench:run"),
    "figures": ("twin.commands.figures:add_args", "twin.commands.figures:run"),
}


def _resolve(ref: str) -> Callable[..., Any]:
    module, func = ref.split(":")
    return getattr(importlib.import_module(module), func)  # type: ignore[no-any-return]


def build_parser(names: list[str] | None = None) -> argparse.ArgumentParser:
    parser = OneLineParser(prog="clutternav", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in names or list(COMMANDS):
        add_args_ref, run_ref = COMMANDS[name]
        try:
            add_args = _resolve(add_args_ref)
        except ModuleNotFoundError as exc:
            if exc.name and add_args_ref.startswith(exc.name):
                continue  # the command's module is not there (yet)
            raise  # a command whose optional dependencies are missing is simply not offered
        p = sub.add_parser(name, help=(add_args.__doc__ or "").strip().splitlines()[0])
        add_args(p)
        p.set_defaults(_run=run_ref)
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
    code = _main(argv)
    from twin.io import exit_now_if_wedged

    exit_now_if_wedged(code)  # a writer a full disk stopped (Rerun) would hang the exit: end now
    return code


def _main(argv: list[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    _quiet_libraries()
    previous = _terminate_as_interrupt()  # before the (slow) imports: SIGTERM is Ctrl-C from now on
    command = argv[0] if argv and argv[0] in COMMANDS else "clutternav"
    try:
        # Build only the requested sub-command's parser when it is known (fast start-up).
        names = [argv[0]] if argv and argv[0] in COMMANDS else None
        parser = build_parser(names)
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # argparse exits 2 on bad usage already (one line: OneLineParser)
            return int(exc.code or 0)
        result = _resolve(args._run)(args)
    except UsageError as exc:
        print(f"clutternav {command}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"clutternav {command}: error: {_os_error(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"clutternav {command}: interrupted", file=sys.stderr)
        return 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    if getattr(args, "json", False) and result is not None:
        print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

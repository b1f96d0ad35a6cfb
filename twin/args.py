"""Argument types of the `clutternav` command line: every value is checked where it is parsed.

Each factory returns an ``argparse`` type function that converts the text and checks its range;
a bad value becomes ``argparse.ArgumentTypeError`` with the accepted range, which the CLI's
parser reports as one line, ``clutternav CMD: error: argument --seed: must be ... got '-1'``,
exit code 2. Nothing here imports the heavy packages (numpy, mujoco, torch).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Iterable

SEED_MAX = 2**32 - 1  # seeds are numpy/gymnasium seeds: non-negative; bounded to 32 bits
PORT_MAX = 65535
MAX_SEEDS = 10_000  # a seed list/range longer than this is a typo, not an evaluation


def int_range(lo: int | None = None, hi: int | None = None, what: str = "an integer") -> Callable[[str], int]:
    """An integer within ``lo..hi`` (either bound may be None: open)."""
    span = _span(lo, hi)

    def parse(text: str) -> int:
        try:
            value = int(text.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {what} {span}, got {text!r}") from None
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            raise argparse.ArgumentTypeError(f"must be {what} {span}, got {value}")
        return value

    parse.__name__ = "int"
    return parse


def float_range(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
                hi_open: bool = False, unit: str = "") -> Callable[[str], float]:
    """A finite float within ``[lo, hi]`` (``lo_open`` / ``hi_open``: exclusive bounds)."""
    parts = []
    if lo is not None:
        parts.append(f"{'>' if lo_open else '>='} {lo:g}")
    if hi is not None:
        parts.append(f"{'<' if hi_open else '<='} {hi:g}")
    span = "a finite number" + (" " + " and ".join(parts) if parts else "") + (f" {unit}" if unit else "")

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {span}, got {text!r}") from None
        bad = not math.isfinite(value)
        if lo is not None:
            bad |= value <= lo if lo_open else value < lo
        if hi is not None:
            bad |= value >= hi if hi_open else value > hi
        if bad:
            raise argparse.ArgumentTypeError(f"must be {span}, got {text!r}")
        return value

    parse.__name__ = "float"
    return parse


def float_list(n: int, lo: float, hi: float, unit: str = "") -> Callable[[str], tuple[float, ...]]:
    """``n`` comma-separated finite floats, each within ``[lo, hi]`` (e.g. six joint values)."""
    one = float_range(lo, hi, unit=unit)

    def parse(text: str) -> tuple[float, ...]:
        parts = [t.strip() for t in text.split(",")]
        if "" in parts and len(parts) > 1:
            raise argparse.ArgumentTypeError(f"has an empty item in {text!r} (a stray comma?); give {n} numbers")
        if len(parts) != n:
            raise argparse.ArgumentTypeError(f"must be {n} comma-separated numbers, got {text!r}")
        return tuple(one(t) for t in parts)

    parse.__name__ = "float list"
    return parse


def _span(lo: int | None, hi: int | None) -> str:
    if lo is not None and hi is not None:
        return f"in {lo}..{hi}"
    if lo is not None:
        return f">= {lo}"
    if hi is not None:
        return f"<= {hi}"
    return ""


seed = int_range(0, SEED_MAX, "a seed (integer)")
port = int_range(1, PORT_MAX, "a TCP port")


def non_empty(text: str) -> str:
    """A name that is not empty (nor only blanks)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must not be empty")
    return text.strip()


def choice(allowed: Iterable[str], what: str = "name") -> Callable[[str], str]:
    """One of ``allowed`` (the message lists them)."""
    names = tuple(allowed)

    def parse(text: str) -> str:
        if text not in names:
            raise argparse.ArgumentTypeError(f"unknown {what} {text!r}; allowed: {', '.join(names)}")
        return text

    parse.__name__ = what
    return parse


def name_list(allowed: Iterable[str] | None = None, what: str = "name",
              check: Callable[[str], str | None] | None = None) -> Callable[[str], tuple[str, ...]]:
    """A comma-separated list of at least one name, no empty item, no repeats; each one of
    ``allowed`` (when given) or accepted by ``check`` (returns an error text or None)."""
    names = tuple(allowed) if allowed is not None else None

    def parse(text: str) -> tuple[str, ...]:
        items = [t.strip() for t in text.split(",")]
        if not any(items):
            raise argparse.ArgumentTypeError(f"names no {what}: {text!r} (give a comma-separated list)")
        if not all(items):
            raise argparse.ArgumentTypeError(f"has an empty {what} in {text!r} (a stray comma?)")
        for item in items:
            problem = check(item) if check is not None else None
            if problem is None and names is not None and item not in names:
                problem = f"unknown {what} {item!r}; allowed: {', '.join(names)}"
            if problem is not None:
                raise argparse.ArgumentTypeError(problem)
        repeated = sorted({i for i in items if items.count(i) > 1})
        if repeated:
            raise argparse.ArgumentTypeError(f"names {what} {', '.join(repeated)} twice")
        return tuple(items)

    parse.__name__ = "list"
    return parse


def seed_list(text: str) -> list[int]:
    """Seeds as ``a-b`` (inclusive) or ``a,b,c``: each in 0..SEED_MAX, at most MAX_SEEDS."""
    form = "'500-504' or '1,2,3'"
    try:
        if "-" in text:
            a, b = (int(x) for x in text.split("-", 1))
            if a > b:
                raise argparse.ArgumentTypeError(f"range {text!r} is empty (first seed > last); like {form}")
            lo, hi, count = a, b, b - a + 1
            seeds: list[int] | None = None
        else:
            items = [x.strip() for x in text.split(",")]
            if not all(items):
                raise argparse.ArgumentTypeError(f"has an empty seed in {text!r}; like {form}")
            seeds = [int(x) for x in items]
            lo, hi, count = min(seeds), max(seeds), len(seeds)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must look like {form} (non-negative integers), got {text!r}") from None
    if lo < 0 or hi > SEED_MAX:
        raise argparse.ArgumentTypeError(f"seeds must be in 0..{SEED_MAX}, got {text!r}")
    if count > MAX_SEEDS:
        raise argparse.ArgumentTypeError(f"names {count} seeds, at most {MAX_SEEDS} allowed")
    return seeds if seeds is not None else list(range(lo, hi + 1))


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line on stderr (exit code 2): the usage
    text stays behind ``--help``."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

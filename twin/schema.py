"""Declared schemas for the project's own JSON formats: one reader per format, one-line errors.

A `Schema` names every field of a JSON object with a *check* (a function that returns the value,
converted where the format says so, or raises `Bad` with what is wrong and what is allowed) and
whether the field is required. Reading refuses, as a `DataError` naming the file and the field:
text that is not UTF-8, text that is not JSON, a JSON value of another kind than an object (a
list, a number), a missing required field, an unknown field, and every value its check refuses
(a mistyped value, NaN or infinity where a number must be finite, a negative count, a name
outside its set). A format version is a field like any other (``text((...))``): a file of
another version is refused by its check. An *open* schema (``open=True``) checks the fields it
names and passes the others through: a record of which a reader uses only a part (an episode's
step record). A schema's `Schema.check` is itself a check, so objects nest.

* `read_bytes` — a file's bytes; only a regular file (a FIFO nobody writes would block for ever).
* `read_json` — a whole file as one JSON value (UTF-8, strict).
* `read_jsonl` — a JSON-lines file: one object per line, each through the schema; a last line
  without its newline that is not JSON (a writer killed mid-line) is skipped, any other bad
  line is refused with its line number.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from twin.errors import DataError

Check = Callable[[Any], Any]


class Bad(ValueError):
    """A value a check refuses: the text completes "field 'x' ..."."""


def _kind(value: Any) -> str:
    names = {dict: "an object", list: "a list", str: "a string", bool: "a boolean", int: "an integer",
             float: "a number", type(None): "null"}
    return names.get(type(value), type(value).__name__)


def integer(lo: int | None = None, hi: int | None = None) -> Check:
    """An integer (not a boolean, not 2.0) in ``lo..hi``."""
    def check(v: Any) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise Bad(f"must be an integer, got {_kind(v)} {v!r}"[:160])
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise Bad(f"must be in {lo if lo is not None else '-inf'}..{hi if hi is not None else 'inf'}, got {v}")
        return v
    return check


def number(lo: float | None = None, hi: float | None = None, nan: bool = False) -> Check:
    """A finite number (an integer is taken as a float) in ``[lo, hi]``; NaN only if ``nan``."""
    def check(v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise Bad(f"must be a number, got {_kind(v)} {v!r}"[:160])
        x = float(v)
        if math.isnan(x) and nan:
            return x
        if not math.isfinite(x):
            raise Bad(f"must be a finite number, got {x}")
        if (lo is not None and x < lo) or (hi is not None and x > hi):
            raise Bad(f"must be in [{lo if lo is not None else '-inf'}, {hi if hi is not None else 'inf'}], got {x}")
        return x
    return check


def text(allowed: tuple[str, ...] | None = None, non_empty: bool = False) -> Check:
    """A string; one of ``allowed`` when given."""
    def check(v: Any) -> str:
        if not isinstance(v, str):
            raise Bad(f"must be a string, got {_kind(v)} {v!r}"[:160])
        if allowed is not None and v not in allowed:
            raise Bad(f"is {v!r}; allowed: {', '.join(allowed)}"[:300])
        if non_empty and not v.strip():
            raise Bad("must not be empty")
        return v
    return check


def boolean(v: Any) -> bool:
    if not isinstance(v, bool):
        raise Bad(f"must be true or false, got {_kind(v)} {v!r}"[:160])
    return v


def optional(inner: Check) -> Check:
    """null, or a value ``inner`` accepts."""
    return lambda v: None if v is None else inner(v)


def list_of(inner: Check, min_len: int = 0, max_len: int | None = None) -> Check:
    """A JSON list (returned as a tuple) whose items ``inner`` accepts."""
    def check(v: Any) -> tuple[Any, ...]:
        if not isinstance(v, list):
            raise Bad(f"must be a list, got {_kind(v)}")
        if len(v) < min_len or (max_len is not None and len(v) > max_len):
            span = f"{min_len}" if min_len == max_len else f"{min_len}..{max_len if max_len is not None else ''}"
            raise Bad(f"must hold {span} items, got {len(v)}")
        out = []
        for i, item in enumerate(v):
            try:
                out.append(inner(item))
            except Bad as exc:
                raise Bad(f"item {i}: {exc}") from None
        return tuple(out)
    return check


def dict_of(inner: Check | None = None) -> Check:
    """A JSON object with string keys; each value through ``inner`` when given."""
    def check(v: Any) -> dict[str, Any]:
        if not isinstance(v, dict):
            raise Bad(f"must be an object, got {_kind(v)}")
        if inner is None:
            return dict(v)
        out = {}
        for k, item in v.items():
            try:
                out[k] = inner(item)
            except Bad as exc:
                raise Bad(f"key {k!r}: {exc}") from None
        return out
    return check


@dataclass(frozen=True)
class Schema:
    """A JSON object's fields: ``fields`` maps a name to its check, ``required`` the names that
    must be present (the others may be absent: the reader's caller supplies their defaults)."""

    name: str  # what the object is, for messages ("eval config", "trial record")
    fields: Mapping[str, Check]
    required: frozenset[str] = frozenset()
    open: bool = False  # other fields allowed (and passed through unchecked): a record read only in part

    def check(self, data: Any) -> dict[str, Any]:
        """``data`` checked field by field (values as the checks return them); `Bad` at the
        first problem, naming the field (so a schema is also the check of a nested object)."""
        if not isinstance(data, dict):
            raise Bad(f"expected a JSON object ({self.name}), got {_kind(data)}")
        unknown = [] if self.open else sorted(set(data) - set(self.fields))
        if unknown:
            raise Bad(f"unknown field {unknown[0]!r} in the {self.name}; known: {', '.join(sorted(self.fields))}"[:400])
        missing = sorted(self.required - set(data))
        if missing:
            raise Bad(f"field {missing[0]!r} of the {self.name} is missing")
        out = {}
        for key, value in data.items():
            if key not in self.fields:  # an open schema's other field
                out[key] = value
                continue
            try:
                out[key] = self.fields[key](value)
            except Bad as exc:
                raise Bad(f"field {key!r} {exc}") from None
        return out

    def read(self, data: Any, where: str) -> dict[str, Any]:
        """`check`, its problem as a `DataError` naming ``where`` (the file, and the line)."""
        try:
            return self.check(data)
        except Bad as exc:
            raise DataError(f"{where}: {exc}") from None


def _decode(raw: bytes, where: str) -> str:
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise DataError(f"{where}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})") from None


def _parse(body: str, where: str) -> Any:
    try:
        return json.loads(body)
    except json.JSONDecodeError as exc:
        raise DataError(f"{where}: not JSON ({exc.msg} at line {exc.lineno} column {exc.colno})") from None
    except RecursionError:
        raise DataError(f"{where}: not JSON (nested too deeply)") from None


def read_bytes(path: Path) -> bytes:
    """The bytes of ``path``, which must be a regular file: a FIFO nobody writes (or a device)
    would block the read for ever, so it is refused (`DataError`)."""
    import stat

    mode = os.stat(path).st_mode  # a missing file: FileNotFoundError (the CLI's one line)
    if not stat.S_ISREG(mode):
        raise DataError(f"{path}: not a regular file (a folder, a FIFO, a device or a socket); give the file itself")
    return Path(path).read_bytes()


def read_json(path: Path) -> Any:
    """The JSON value in ``path`` (a regular file, strict UTF-8); `DataError` naming the file otherwise."""
    return _parse(_decode(read_bytes(path), str(path)), str(path))


def read_jsonl(path: Path, schema: Schema) -> Iterator[tuple[str, dict[str, Any]]]:
    """Each line of ``path`` through ``schema``, with its place (``"<path> line <n>"``) for
    further messages (blank lines skipped; a last line without its newline that is not JSON is
    the trace of a killed writer and skipped)."""
    raw = read_bytes(path)
    lines = raw.split(b"\n")
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        where = f"{path} line {n}"
        body = _decode(line, where)
        if n == len(lines):  # no newline after it: the writer may have died mid-line
            try:
                value = json.loads(body)
            except (json.JSONDecodeError, RecursionError):
                continue
        else:
            value = _parse(body, where)
        yield where, schema.read(value, where)

"""Hypothesis generators of hostile input for every reader of the project, and for the CLI's options.

Each file generator starts from a valid document of its format (the ones `tests/bad_files.py`
doctors by hand) and mutates it the way a hostile user or another program version would: a field
dropped, an unknown field added, a value replaced by any JSON value (NaN, ±inf, huge integers,
text, lists, nested objects), the whole document replaced, the serialised bytes truncated, a byte
flipped or a Latin-1 / binary blob prepended. `tests/test_fuzz.py` feeds them to the readers
(the property: a clean parse or the project's one-line error, `twin.errors.ClutterNavError`);
`scripts/hostile_run.py` draws fixed examples of them for its CLI run (`collect`).

Budgets: `PROFILES` (``HYPOTHESIS_PROFILE=default`` in the default suite, ``large`` in
``make test-slow``).
"""

from __future__ import annotations

import json
import math
import os
from typing import Any

from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

# Examples per generator in each profile: the default suite's whole fuzz file stays under 30 s.
PROFILES = {"default": 25, "large": 1000}
for _name, _n in PROFILES.items():
    settings.register_profile(_name, max_examples=_n, deadline=None, database=None, derandomize=_name == "default",
                              suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                                     HealthCheck.data_too_large])
PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "default")
settings.load_profile(PROFILE)

# Any JSON value a foreign writer could produce (Python's json also writes NaN and Infinity).
_scalars = st.one_of(st.none(), st.booleans(), st.integers(), st.integers(-2**70, 2**70),
                     st.floats(allow_nan=True, allow_infinity=True),
                     st.sampled_from([math.nan, math.inf, -math.inf, -1, 0, 1e300, -1e-300, 2**63]),
                     st.text(max_size=20), st.sampled_from(["", " ", "nan", "inf", "-1", "1e9", "\u00e9", "\x00"]))
json_values = st.recursive(_scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                             st.dictionaries(st.text(max_size=8), inner, max_size=4)),
                           max_leaves=10)


@st.composite
def mutated(draw: st.DrawFn, base: Any, depth: int = 2) -> Any:
    """``base`` (a JSON document) with a few mutations, nested objects and lists included."""
    if draw(st.integers(0, 19)) == 0:
        return draw(json_values)  # another document altogether
    if isinstance(base, dict) and base and depth > 0:
        doc = dict(base)
        for _ in range(draw(st.integers(1, 3))):
            op = draw(st.sampled_from(["drop", "add", "replace", "recurse", "recurse"]))
            keys = sorted(doc)
            if op == "add" or not keys:
                doc[draw(st.sampled_from(["colour", "", "format", *keys]))] = draw(json_values)
                continue
            key = draw(st.sampled_from(keys))
            if op == "drop":
                doc.pop(key)
            elif op == "replace":
                doc[key] = draw(json_values)
            else:
                doc[key] = draw(mutated(doc[key], depth - 1))
        return doc
    if isinstance(base, list) and base and depth > 0:
        items = list(base)
        op = draw(st.sampled_from(["drop", "append", "recurse"]))
        k = draw(st.integers(0, len(items) - 1))
        if op == "drop":
            items.pop(k)
        elif op == "append":
            items.append(draw(json_values))
        else:
            items[k] = draw(mutated(items[k], depth - 1))
        return items
    return draw(st.one_of(json_values, st.just(base)))


@st.composite
def damaged_bytes(draw: st.DrawFn, body: bytes) -> bytes:
    """``body`` unchanged, truncated, with a byte changed, or with foreign bytes in front."""
    op = draw(st.sampled_from(["keep", "keep", "truncate", "flip", "prefix", "empty"]))
    if op == "truncate" and body:
        return body[:draw(st.integers(0, len(body) - 1))]
    if op == "flip" and body:
        k = draw(st.integers(0, len(body) - 1))
        return body[:k] + bytes([draw(st.integers(0, 255))]) + body[k + 1:]
    if op == "prefix":
        return draw(st.sampled_from([b"\xef\xbb\xbf", b"\xe9t\xe9", b"\x00\xff", b"[", b"{"])) + body
    if op == "empty":
        return b""
    return body


def _dumps(doc: Any) -> bytes:
    return json.dumps(doc).encode()


def json_file(base: Any) -> st.SearchStrategy[bytes]:
    """The bytes of a mutated ``base`` document, sometimes damaged further."""
    return mutated(base).map(_dumps).flatmap(damaged_bytes)


def jsonl_file(record: dict[str, Any]) -> st.SearchStrategy[bytes]:
    """A JSON-lines file of 1..4 mutated copies of ``record``."""
    lines = st.lists(mutated(record).map(_dumps), min_size=1, max_size=4)
    return lines.map(lambda ls: b"\n".join(ls) + b"\n").flatmap(damaged_bytes)


# ---- foreign formats ----------------------------------------------------------------------
_cells = st.one_of(st.sampled_from(["nan", "inf", "-inf", "", "x", "1e400", "0.001", "-5", "1" * 300]),
                   st.floats(allow_nan=True, allow_infinity=True).map(repr), st.text(max_size=6))


@st.composite
def rtde_csv(draw: st.DrawFn) -> bytes:
    """A ur_rtde file recording (timestamp, target_q_0..5, actual_q_0..5) with damaged cells,
    columns, rows and bytes."""
    head = ["timestamp"] + [f"{k}_{j}" for k in ("target_q", "actual_q") for j in range(6)]
    n = draw(st.integers(0, 40))
    body = [[f"{0.002 * i:.3f}"] + [f"{0.01 * i:.4f}"] * 12 for i in range(n)]
    for _ in range(draw(st.integers(0, 4))):
        op = draw(st.sampled_from(["cell", "drop_col", "short_row", "swap", "header"]))
        if op == "cell" and body:
            row = body[draw(st.integers(0, n - 1))]
            if row:
                row[draw(st.integers(0, len(row) - 1))] = draw(_cells)
        elif op == "drop_col" and len(head) > 1:
            j = draw(st.integers(0, len(head) - 1))
            head = head[:j] + head[j + 1:]
            body = [r[:j] + r[j + 1:] for r in body]
        elif op == "short_row" and body:
            k = draw(st.integers(0, n - 1))
            body[k] = body[k][:draw(st.integers(0, 12))]
        elif op == "swap" and n > 1:
            a, b = draw(st.integers(0, n - 1)), draw(st.integers(0, n - 1))
            body[a], body[b] = body[b], body[a]
        elif op == "header":
            head = [*head, draw(st.sampled_from(["timestamp", "x", "\"", ""]))]
    text = "\n".join(",".join(r) for r in [head, *body]) + "\n"
    return draw(damaged_bytes(text.encode()))


_numbers = st.one_of(st.sampled_from(["0", "0.05", "-0.05", "1000", "1e9", "nan", "inf", "-inf", "x", "", "1e-9"]),
                     st.floats(-1e6, 1e6, allow_nan=False).map(repr))


@st.composite
def obj_mesh(draw: st.DrawFn) -> bytes:
    """An OBJ mesh: a box of generated extents (mm to km), then damaged vertex and face lines."""
    sx, sy, sz = (draw(st.sampled_from([0.0005, 0.003, 0.05, 0.1, 3.0, 1000.0])) for _ in range(3))
    lines = [f"v {x} {y} {z}" for x in (0, sx) for y in (0, sy) for z in (0, sz)]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    lines += [f"f {' '.join(str(i + 1) for i in q)}" for q in quads]
    for _ in range(draw(st.integers(0, 3))):
        k = draw(st.integers(0, len(lines) - 1))
        op = draw(st.sampled_from(["vertex", "face", "face_index", "drop", "object"]))
        if op == "vertex":
            lines[k] = "v " + " ".join(draw(_numbers) for _ in range(draw(st.integers(0, 4))))
        elif op == "face":
            lines[k] = "f " + " ".join(draw(st.sampled_from(["1", "-1", "0", "99", "x", "1/2/3", "//", "-99"]))
                                       for _ in range(draw(st.integers(0, 5))))
        elif op == "face_index":
            lines.append(f"f 1 2 {draw(st.integers(-20, 20))}")
        elif op == "drop":
            lines.pop(k)
        else:
            lines.insert(k, draw(st.sampled_from(["o", "o part", "g", "g x y"])))
    return draw(damaged_bytes(("\n".join(lines) + "\n").encode()))


@st.composite
def urdf(draw: st.DrawFn) -> bytes:
    """A YCB ``model.urdf`` whose mass is any text (numbers, inf, nan, words) or whose XML is broken."""
    mass = draw(st.one_of(_numbers, st.text(max_size=8)))
    body = f'<robot name="t"><link name="l"><inertial><mass value="{mass}"/></inertial></link></robot>'
    if draw(st.booleans()):
        body = body.replace('value="', draw(st.sampled_from(['value="', 'value=', 'valu="', '"'])), 1)
    return draw(damaged_bytes(body.encode("utf-8", "surrogatepass")))


# ---- CLI options ----------------------------------------------------------------------------
option_values = st.one_of(
    st.sampled_from(["", " ", ",", ",,", "-1", "0", "1", "1e9", "1e-300", "nan", "inf", "-inf", "0x10", "1_0",
                     "4294967296", "2-1", "a,,b", "stack,stack", "\u00e9", "--json", "-", "1,2,3,4,5,6,7"]),
    st.integers(-2**40, 2**40).map(str), st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=12))


def collect(strategy: st.SearchStrategy[Any], n: int, seed: int = 0) -> list[Any]:
    """Up to ``n`` examples of ``strategy``, the same ones for the same ``seed`` (for scripts that
    want generated cases without a test runner: `scripts/hostile_run.py`)."""
    from hypothesis import seed as fixed_seed

    out: list[Any] = []

    @fixed_seed(seed)
    @settings(max_examples=n, database=None, derandomize=False, deadline=None, phases=[Phase.generate],
              suppress_health_check=list(HealthCheck))
    @given(strategy)
    def draw(x: Any) -> None:
        if len(out) < n:
            out.append(x)

    draw()
    return out

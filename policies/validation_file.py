"""The critic validation file of ``clutternav critic-eval --out DIR`` (``<critic>_<mode>.json``),
declared once: written by `critic_eval.run`, read by ``critic-eval --table DIR``.

Fields: ``format`` (`FORMAT`; files written before it existed are version 1), ``weights`` (the
critic file judged), ``features`` (its feature set), ``trained_mode`` / ``trained_steps`` (from
its metadata), ``judged_mode`` (``delete`` or ``physical``: how the true cost was measured),
``seeds`` (as given), ``results`` (a row per scenario: scenes and objects counted, Spearman ρ
mean / min / with 1 cm ties / on the graspable objects, each in [-1, 1] or NaN where every
true cost tied; ``best_in_top3`` a share in [0, 1]) and ``scenes`` (the per-scene detail).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from twin.schema import Schema, dict_of, integer, list_of, number, optional, read_json, text

FORMAT = "clutternav-critic-eval/1"
_rho = number(-1.0, 1.0, nan=True)
ROW_SCHEMA = Schema("result row", {
    "scenario": text(non_empty=True), "scenes": integer(0), "objects_scored": integer(0),
    "spearman_mean": _rho, "spearman_min": _rho, "spearman_ties_mean": _rho, "spearman_feasible_mean": _rho,
    "best_in_top3": number(0.0, 1.0, nan=True), "seeds": list_of(integer(0)),
}, required=frozenset({"scenario", "spearman_mean", "spearman_ties_mean", "best_in_top3"}))
VALIDATION_SCHEMA = Schema("critic validation", {
    "format": text((FORMAT,)), "weights": text(non_empty=True), "features": optional(text()),
    "trained_mode": text(), "trained_steps": integer(0), "judged_mode": text(("delete", "physical")),
    "seeds": text(), "results": list_of(ROW_SCHEMA.check, min_len=1), "scenes": list_of(dict_of()),
}, required=frozenset({"weights", "judged_mode", "results"}))


def read_validation(path: Path) -> dict[str, Any]:
    """One validation file, checked (`DataError` naming the file and the field)."""
    data = VALIDATION_SCHEMA.read(read_json(path), str(path))
    data["results"] = [dict(r) for r in data["results"]]
    return data

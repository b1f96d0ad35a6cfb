"""One ClutterNav decision as plain data: the per-object scores that the recording's decision
view and the PNG figures (the paper's Figs. 7–9) are both drawn from.

For the objects present at a step (in slot order), `DecisionStep` holds

    q  removability Q_i (the critic's value, unitless),
    g  influence G_i (signed integrated gradient toward the target, unitless; shown as |G_i|),
    s  combined score S_i = minmax(Q)_i + minmax(|G|)_i in [0, 2],

plus which of them is the target and which was chosen. It is built from an episode's step
record (`twin.rl.episode.StepRecord` as JSON: ``decision`` = ``{"q": [...], "influence": [...],
"score": [...], "choice": slot}`` per slot, None for empty slots) with `DecisionStep.from_record`,
and travels through a recording as JSON (`to_json` / `from_json`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from twin.errors import UsageError
from twin.schema import Schema, integer, list_of, number, optional, text

SCORES = ("g", "q", "s")  # the figures' order: influence, removability, combined (Figs. 7, 8, 9)
SCORE_TITLES = {"g": "influence |G|", "q": "removability Q", "s": "combined score S"}


_scores = list_of(optional(number()), max_len=10000)
# The parts of a step record (``clutternav demo/run --json``) the figures read; the rest passes through.
DECISION_SCHEMA = Schema("decision", {
    "q": _scores, "influence": _scores, "score": _scores, "choice": optional(integer(0, 9999)),
    "names": list_of(optional(text())),
}, open=True)
STEP_SCHEMA = Schema("step record", {
    "decision": optional(DECISION_SCHEMA.check), "slot": integer(0, 9999), "object": optional(text()),
    "target_slot": optional(integer(0, 9999)), "names": list_of(optional(text())),
}, open=True)


@dataclass(frozen=True)
class DecisionStep:
    """Scores of the objects present at step ``step`` (0-based); arrays (n,), n >= 1."""

    step: int
    labels: tuple[str, ...]
    slots: tuple[int, ...]
    q: NDArray[np.float64]
    g: NDArray[np.float64]
    s: NDArray[np.float64]
    chosen: int  # index into labels
    target: int | None  # index into labels; None when the target is not among them
    time_s: float = 0.0  # sim time of the decision, s

    def __post_init__(self) -> None:
        n = len(self.labels)
        if n == 0 or len(self.slots) != n or any(np.shape(a) != (n,) for a in (self.q, self.g, self.s)):
            raise UsageError(f"decision step {self.step}: labels, slots, q, g, s must have one entry per "
                             f"object (n >= 1), got {n}, {len(self.slots)}, {np.shape(self.q)}, "
                             f"{np.shape(self.g)}, {np.shape(self.s)}")
        if not 0 <= self.chosen < n or (self.target is not None and not 0 <= self.target < n):
            raise UsageError(f"decision step {self.step}: chosen {self.chosen} / target {self.target} "
                             f"must index the {n} objects")

    def values(self, key: str) -> NDArray[np.float64]:
        """Per-object values of ``key`` in ``SCORES`` as plotted: |G| for ``g``."""
        if key not in SCORES:
            raise UsageError(f"score must be one of {', '.join(SCORES)}, got {key!r}")
        v = getattr(self, key)
        return np.abs(v) if key == "g" else np.asarray(v, dtype=np.float64)

    @classmethod
    def check_record(cls, record: Any, where: str) -> dict[str, Any]:
        """An episode's step record as `from_record` reads it, checked (`STEP_SCHEMA`): the
        planner's scores finite numbers (null for a slot without scores), slots and the choice
        non-negative integers, names strings; `DataError` naming ``where`` and the field."""
        return STEP_SCHEMA.read(record, where)

    @classmethod
    def from_record(cls, step: int, record: dict[str, Any], names: list[str | None] | None = None,
                    time_s: float = 0.0) -> DecisionStep:
        """From one step record (see the module docstring). ``names`` (per slot) label the objects;
        without them (``clutternav run --json``) they are ``slot k``, the chosen one its name."""
        d = record.get("decision") or {}
        if not all(isinstance(d.get(k), list | tuple) for k in ("q", "influence", "score")):
            raise UsageError(f"step {step} has no planner scores (decision.q / influence / score); "
                             "only ClutterNav episodes carry them")
        q, g, s = d["q"], d["influence"], d["score"]
        if not len(q) == len(g) == len(s):
            raise UsageError(f"step {step}: decision.q / influence / score differ in length")
        slots = [k for k in range(len(q)) if q[k] is not None and s[k] is not None and g[k] is not None]
        choice = d.get("choice")
        chosen_slot = int(record.get("slot", -1) if choice is None else choice)
        if chosen_slot not in slots:
            raise UsageError(f"step {step}: the chosen slot {chosen_slot} has no scores")
        names = list(record.get("names") or d.get("names") or names or [])

        def label(k: int) -> str:
            if k < len(names) and names[k]:
                return str(names[k])
            return str(record.get("object")) if k == chosen_slot and record.get("object") else f"slot {k}"

        target_slot = record.get("target_slot")
        return cls(step, tuple(label(k) for k in slots), tuple(slots),
                   np.array([q[k] for k in slots], float), np.array([g[k] for k in slots], float),
                   np.array([s[k] for k in slots], float), slots.index(chosen_slot),
                   slots.index(target_slot) if target_slot in slots else None, float(time_s))

    def to_json(self) -> str:
        return json.dumps({"step": self.step, "labels": list(self.labels), "slots": list(self.slots),
                           "q": self.q.tolist(), "g": self.g.tolist(), "s": self.s.tolist(),
                           "chosen": self.chosen, "target": self.target, "time_s": self.time_s})

    @classmethod
    def from_json(cls, text: str) -> DecisionStep:
        try:
            d = json.loads(text)
            return cls(int(d["step"]), tuple(d["labels"]), tuple(int(k) for k in d["slots"]),
                       np.array(d["q"], float), np.array(d["g"], float), np.array(d["s"], float),
                       int(d["chosen"]), None if d["target"] is None else int(d["target"]), float(d["time_s"]))
        except (ValueError, KeyError, TypeError) as exc:
            raise UsageError(f"malformed decision record: {exc}") from None

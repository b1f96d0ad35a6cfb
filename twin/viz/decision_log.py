"""The decision view of one step: why the planner took the object it took, in the recording.

Entities (3-D ones in the base frame, m), all logged at the stream's current time::

    decision/record                     AnyValues ``decision``: the `DecisionStep` as JSON
    decision/charts/<score>/objects     BarChart  one bar per object (x = object index 0..n-1)
    decision/charts/<score>/target      BarChart  the target's bar (red)
    decision/charts/<score>/chosen      BarChart  the chosen object's bar (gold; wins if = target)
    decision/boxes/<score>              Boxes3D   every object's box, edges coloured by the score
                                                  (label "name S=1.23" on hover)
    decision/target, decision/chosen    Boxes3D   red outline on the target, gold box on the choice
    decision/legend                     TextDocument  colour scale and the per-object table

``<score>`` is ``influence_G`` (|G|), ``removability_Q`` and ``score_S``. Box colours run from
dark blue (the step's lowest value) through teal and green to yellow (its highest), min-max over
the objects of that step; the legend states both ends and which one the boxes show.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr
from numpy.typing import NDArray
from rerun.components import FillMode

from twin.errors import UsageError
from twin.geometry.box import Box
from twin.viz.charts import log_marked_bars
from twin.viz.decision import SCORE_TITLES, SCORES, DecisionStep
from twin.viz.geometry import quat_xyzw

ROOT = "decision"
CHART_PATHS = {"g": "influence_G", "q": "removability_Q", "s": "score_S"}
TARGET_RGB, CHOSEN_RGB, OTHER_RGB = (230, 40, 40), (255, 200, 0), (120, 160, 200)
# A viridis-like ramp (low -> high): dark blue, blue, teal, green, yellow.
_RAMP = np.array([[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], float)


def ramp(values: NDArray[np.float64]) -> NDArray[np.uint8]:
    """RGB (N, 3) for ``values``, min-max normalised (a constant vector maps to the low end)."""
    v = np.nan_to_num(np.asarray(values, dtype=np.float64))
    span = float(v.max() - v.min()) if v.size else 0.0
    u = (v - v.min()) / span if span > 0 else np.zeros_like(v)
    x = u * (len(_RAMP) - 1)
    k = np.minimum(x.astype(int), len(_RAMP) - 2)
    f = (x - k)[:, None]
    return np.round(_RAMP[k] * (1 - f) + _RAMP[k + 1] * f).astype(np.uint8)


def _boxes(boxes: Sequence[Box], colors: NDArray[np.uint8], labels: list[str], *, grow: float = 0.0,
           solid: bool = False, radius: float = 0.005, show_labels: bool = True) -> rr.Boxes3D:
    n = len(boxes)
    return rr.Boxes3D(
        centers=np.array([b.pos for b in boxes], np.float32).reshape(n, 3),
        half_sizes=(0.5 * np.array([b.size for b in boxes], np.float32) + grow).reshape(n, 3),
        quaternions=[rr.Quaternion(xyzw=quat_xyzw(b.quat)) for b in boxes],
        colors=colors, labels=labels, radii=radius, show_labels=show_labels,
        fill_mode=FillMode.Solid if solid else FillMode.MajorWireframe,
    )


def legend_markdown(step: DecisionStep, color_by: str = "s") -> str:
    """The legend panel: colour scale, marks, and every object's Q, |G|, S."""
    v = step.values(color_by)
    lo, hi = int(np.argmin(v)), int(np.argmax(v))
    target = step.labels[step.target] if step.target is not None else "not among the objects"
    lines = [
        f"### Step {step.step + 1}: chose **{step.labels[step.chosen]}** (gold), target **{target}** (red)",
        f"Boxes coloured by **{SCORE_TITLES[color_by]}**: dark blue = lowest ({v[lo]:.3g}, {step.labels[lo]})"
        f" → teal → green → yellow = highest ({v[hi]:.3g}, {step.labels[hi]}). The entities "
        f"`decision/boxes/{CHART_PATHS['q']}` and `…/{CHART_PATHS['g']}` colour the same boxes by Q and |G|.",
        "Bar charts below the 3-D view: one bar per object (x = # in the table), gold = chosen, red = target.",
        "",
        "| # | object | Q | \\|G\\| | S | |",
        "|---|---|---|---|---|---|",
    ]
    for i, name in enumerate(step.labels):
        mark = " ".join(m for m, on in (("chosen", i == step.chosen), ("target", i == step.target)) if on)
        lines.append(f"| {i} | {name} | {step.q[i]:.3f} | {abs(step.g[i]):.3g} | {step.s[i]:.3f} | {mark} |")
    return "\n".join(lines)


def log_decision(stream: rr.RecordingStream, step: DecisionStep, boxes: Sequence[Box] | None = None,
                 color_by: str = "s") -> None:
    """Log ``step`` (see the module docstring); ``boxes`` (one per object of ``step``, same order)
    for the 3-D part, none to log the charts and the record only."""
    stream.log(f"{ROOT}/record", rr.AnyValues(decision=step.to_json()))
    marks = {"chosen": (step.chosen, CHOSEN_RGB), "target": (step.target, TARGET_RGB)}
    for key in SCORES:
        log_marked_bars(stream, f"{ROOT}/charts/{CHART_PATHS[key]}", step.values(key), marks, color=OTHER_RGB)
    stream.log(f"{ROOT}/legend", rr.TextDocument(legend_markdown(step, color_by), media_type="text/markdown"))
    if boxes is None:
        return
    if len(boxes) != len(step.labels):
        raise UsageError(f"log_decision needs one box per object ({len(step.labels)}), got {len(boxes)}")
    for key in SCORES:
        v = step.values(key)
        labels = [f"{n} {key.upper()}={x:.2f}" for n, x in zip(step.labels, v, strict=True)]
        stream.log(f"{ROOT}/boxes/{CHART_PATHS[key]}",
                   _boxes(boxes, ramp(v), labels, grow=0.002, show_labels=False))  # labels on hover
    stream.log(f"{ROOT}/chosen", _boxes([boxes[step.chosen]], np.array([CHOSEN_RGB], np.uint8),
                                        [f"chosen: {step.labels[step.chosen]}"], grow=0.004, solid=True))
    if step.target is not None:
        stream.log(f"{ROOT}/target", _boxes([boxes[step.target]], np.array([TARGET_RGB], np.uint8),
                                            [f"target: {step.labels[step.target]}"], grow=0.008, radius=0.007))
    else:
        stream.log(f"{ROOT}/target", rr.Clear(recursive=False))

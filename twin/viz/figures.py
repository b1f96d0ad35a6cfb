"""The paper's Figs. 7–9 for any episode: per-step bar charts of influence |G|, removability Q
and combined score S, as PNG (matplotlib, Agg), one panel (column) per step.

Each figure holds one score; panel k shows step k's objects left to right in slot order (the
x labels name them), bars blue-grey, the target red, the chosen object gold (gold with a red
edge when the target itself is chosen). Rows wrap after `MAX_COLUMNS` steps. Values are the
unitless planner scores of `twin.viz.decision.DecisionStep`; each panel has its own y-range
(|G| spans orders of magnitude between steps). Files are written atomically (temporary file +
rename, `twin.io.atomic_path`); the same steps give byte-identical files.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from twin.errors import UsageError
from twin.io import atomic_path
from twin.viz.decision import SCORE_TITLES, DecisionStep

MAX_COLUMNS = 4
FILES = {"g": "fig7_influence_G.png", "q": "fig8_removability_Q.png", "s": "fig9_score_S.png"}
FIG_NUMBER = {"g": 7, "q": 8, "s": 9}
COLORS = {"objects": "#7aa0c8", "target": "#e62828", "chosen": "#ffc800"}


def _bar_colors(step: DecisionStep) -> tuple[list[str], list[str]]:
    face = [COLORS["objects"]] * len(step.labels)
    edge = ["none"] * len(step.labels)
    if step.target is not None:
        face[step.target] = COLORS["target"]
    face[step.chosen] = COLORS["chosen"]
    if step.target == step.chosen:
        edge[step.chosen] = COLORS["target"]
    return face, edge


def write_figures(steps: Sequence[DecisionStep], out_dir: str | Path, title: str = "") -> dict[str, Path]:
    """Write the three figures into ``out_dir`` (created if missing); returns score -> path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    if not steps:
        raise UsageError("no decision steps to plot (the episode has no ClutterNav decisions)")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} is a file; give a folder")
    out.mkdir(parents=True, exist_ok=True)
    n = len(steps)
    cols = min(n, MAX_COLUMNS)
    rows = math.ceil(n / cols)
    width = max(4.5, 1.0 + cols * max(2.6, 0.22 * max(len(s.labels) for s in steps)))
    written: dict[str, Path] = {}
    for key, name in FILES.items():
        fig, axes = plt.subplots(rows, cols, figsize=(width, 1.0 + 2.9 * rows), squeeze=False)
        for ax in axes.ravel()[n:]:
            ax.set_visible(False)
        for ax, step in zip(axes.ravel(), steps, strict=False):
            v = step.values(key)
            face, edge = _bar_colors(step)
            ax.bar(np.arange(v.size), v, color=face, edgecolor=edge, linewidth=1.5)
            ax.set_xticks(np.arange(v.size), step.labels, rotation=90, fontsize=6)
            ax.tick_params(axis="y", labelsize=7)
            ax.set_title(f"step {step.step + 1}: {step.labels[step.chosen]}", fontsize=8)
            ax.grid(axis="y", alpha=0.3)
        for r in range(rows):
            axes[r, 0].set_ylabel(SCORE_TITLES[key], fontsize=8)
        handles = [Patch(color=c, label=k) for k, c in COLORS.items()]
        fig.legend(handles=handles, loc="upper right", ncol=3, fontsize=8, frameon=False)
        fig.suptitle(f"Fig. {FIG_NUMBER[key]}: {SCORE_TITLES[key]} per step" + (f" — {title}" if title else ""),
                     fontsize=10, x=0.01, ha="left")
        fig.tight_layout(rect=(0, 0, 1, 0.94))
        path = out / name
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=120, metadata={"Software": None})
        plt.close(fig)
        written[key] = path
    return written

"""Plots people would rather look at than read: training curves (PNG, written atomically)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from twin.io import atomic_path


def read_progress(log_dir: Path) -> dict[str, np.ndarray]:
    """Concatenate SB3's ``progress*.csv`` files of a (possibly resumed) run, ordered by step."""
    rows: list[dict[str, str]] = []
    for f in sorted(Path(log_dir).glob("progress*.csv")):
        with f.open() as fh:
            rows += list(csv.DictReader(fh))
    keys = {k for r in rows for k in r}
    out = {}
    for k in keys:
        vals = [float(r[k]) if r.get(k) not in (None, "") else np.nan for r in rows]
        out[k] = np.array(vals)
    if "time/total_timesteps" in out:
        order = np.argsort(out["time/total_timesteps"], kind="stable")
        out = {k: v[order] for k, v in out.items()}
    return out


def plot_progress(log_dir: Path, png: Path, panels: tuple[tuple[str, str], ...], title: str) -> Path:
    """One panel per (progress.csv column, panel title) against environment steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from twin.errors import UsageError

    data = read_progress(Path(log_dir))
    if "time/total_timesteps" not in data:
        raise UsageError(f"no training progress in {log_dir} (progress*.csv missing or empty)")
    x = data["time/total_timesteps"]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.4 * len(panels) + 1, 3.6), squeeze=False)
    for ax, (key, label) in zip(axes[0], panels, strict=True):
        y = data.get(key)
        if y is not None and np.isfinite(y).any():
            ok = np.isfinite(y)
            ax.plot(x[ok], y[ok], lw=1.5)
        ax.set_xlabel("environment steps")
        ax.set_title(label)
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    png = Path(png)
    with atomic_path(png) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return png


def plot_training(log_dir: Path, png: Path, title: str = "training") -> Path:
    """The critic's training curve: mean episode reward and critic loss."""
    return plot_progress(log_dir, png, (("rollout/ep_rew_mean", "episode reward (mean)"),
                                        ("train/critic_loss", "critic loss")), title)


def plot_label_training(curve: list[dict[str, float]], png: Path, title: str) -> Path:
    """Supervised training on dense labels: train and validation loss per epoch, one panel per
    loss term present (total, Q regression, ranking, exposure)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    terms = [t for t in ("loss", "q", "rank", "exposure") if f"train_{t}" in curve[0]]
    fig, axes = plt.subplots(1, len(terms), figsize=(3.6 * len(terms) + 1, 3.4), squeeze=False)
    epochs = [row["epoch"] for row in curve]
    for ax, t in zip(axes[0], terms, strict=True):
        for split, style in (("train", "-"), ("val", "--")):
            ax.plot(epochs, [row.get(f"{split}_{t}", np.nan) for row in curve], style, lw=1.5, label=split)
        ax.set_xlabel("epoch")
        ax.set_title({"loss": "total loss", "q": "Q (Huber)", "rank": "ranking", "exposure": "exposure (Huber)"}[t])
        ax.grid(alpha=0.3)
    axes[0][0].legend()
    fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(png) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return Path(png)

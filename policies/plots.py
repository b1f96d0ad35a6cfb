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


def plot_training(log_dir: Path, png: Path, title: str = "training") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = read_progress(log_dir)
    x = data.get("time/total_timesteps", np.arange(len(next(iter(data.values()), []))))
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for key, ax, label in (("rollout/ep_rew_mean", axes[0], "episode reward (mean)"),
                           ("train/critic_loss", axes[1], "critic loss")):
        y = data.get(key)
        if y is not None and np.isfinite(y).any():
            ok = np.isfinite(y)
            ax.plot(x[ok], y[ok], lw=1.5)
        ax.set_xlabel("environment steps")
        ax.set_title(label)
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(png) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return png

"""Statistics of an evaluation a reviewer accepts: bootstrap intervals and paired tests.

* `bootstrap_ci` — the 95 % percentile bootstrap interval of a mean: ``n_boot`` resamples with
  replacement (a seeded generator: same data, same interval), the 2.5th and 97.5th percentiles
  of the resampled means. Fewer than two values give no interval (NaN).
* `paired_test` — a baseline against ClutterNav on the same scenario seeds (every trial k of
  every policy faces the same pile): the Wilcoxon signed-rank test (scipy, two-sided, zero
  differences dropped as Wilcoxon's original method does) on the per-seed differences, with
  the mean difference (baseline − ClutterNav). Removals are compared on seeds where both
  reached the target; disturbance on every seed both finished. Below 6 pairs (or with every
  difference zero) no p-value is given: the test cannot reach 0.05 there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

MIN_PAIRS = 6


def bootstrap_ci(values: Sequence[float], n_boot: int = 2000, seed: int = 0,
                 level: float = 0.95) -> tuple[float, float]:
    a = np.asarray(values, float)
    if len(a) < 2:
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    means = a[rng.integers(0, len(a), size=(n_boot, len(a)))].mean(axis=1)
    lo, hi = np.percentile(means, [100 * (1 - level) / 2, 100 * (1 + level) / 2])
    return float(lo), float(hi)


def paired_test(baseline: dict[int, float], reference: dict[int, float]) -> dict[str, float | int]:
    """Wilcoxon signed-rank on seeds present in both (values keyed by scenario seed)."""
    from scipy.stats import wilcoxon

    seeds = sorted(set(baseline) & set(reference))
    diff = np.array([baseline[s] - reference[s] for s in seeds], float)
    out: dict[str, float | int] = {"pairs": len(seeds), "p_value": math.nan,
                                   "mean_difference": float(diff.mean()) if len(diff) else math.nan}
    if len(seeds) >= MIN_PAIRS and np.any(diff != 0):
        out["p_value"] = float(wilcoxon(diff, zero_method="wilcox", alternative="two-sided").pvalue)
    return out

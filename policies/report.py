"""Evaluation outputs: results.json, results.csv, results.md (paper-style tables) and PNG plots,
each written to a temporary file and renamed."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from policies.evaluation import PAIRED_REFERENCES, PAPER_DISTURBANCE, PAPER_REMOVALS, EvalConfig
from twin.io import atomic_path

LABELS = {
    "clutternav": "ClutterNav",
    "random": "Random",
    "conservative": "Conservative",
    "sac_her": "SAC+HER (deletion-trained actor)",
    "geometric": "Geometric",
    "oracle": "Oracle (1-step)",
    "clutternav_exposure": "ClutterNav-E (exposure)",
    "lookahead": "Lookahead (twin search)",
}
CSV_FIELDS = (
    "scenario",
    "policy",
    "trials",
    "crashed",
    "removals_mean",
    "removals_std",
    "disturbance_mean_m",
    "disturbance_std_m",
    "success_rate",
    "grasp_success_rate",
    "episode_time_mean_s",
    "sim_time_mean_s",
    "moved_far_mean",
    "stuck",
    "capped",
    "pushes",
    "predictions",
    "prediction_match_rate",
)
# The paper's hardware table (real UR5e + 3F, 5 trials per setting): removals, objects moved > 5 cm.
PAPER_HARDWARE = {"hw_surface": (1.0, 0.0), "hw_occluded": (6.67, 0.5), "hw_perimeter": (5.25, 0.25)}


def _pm(m: float, s: float, digits: int) -> str:
    return "–" if not math.isfinite(m) else f"{m:.{digits}f} ± {s:.{digits}f}"


def _ci(m: float, ci: Any, digits: int) -> str:
    if not math.isfinite(m):
        return "–"
    lo, hi = ci
    return f"{m:.{digits}f}" + (f" [{lo:.{digits}f}, {hi:.{digits}f}]" if math.isfinite(lo) else "")


def _weights_line(cfg: EvalConfig) -> str:
    """Which critic and which SAC+HER actor the policies used, and what removals each was trained on."""
    import json as _json

    from policies.her import SHIPPED as HER_SHIPPED
    from policies.weights import resolve_weights

    def trained(path: Path, sha: str = "") -> str:
        digest = f", SHA-256 {sha[:12]}…" if sha else ""
        try:  # the sidecar is for people: a missing or doctored one only shortens the line
            return described(path, _json.loads(path.with_suffix(".json").read_text()), digest)
        except (OSError, ValueError, TypeError, AttributeError, KeyError):
            return f"`{path.name}`" + (f" ({digest[2:]})" if sha else "")

    def described(path: Path, meta: dict[str, Any], digest: str) -> str:
        n = len(meta.get("feature_names") or []) or meta.get("n_features")
        feats = f", {n} features" if n else ""
        mode, steps = meta.get("removal_mode", "?"), meta.get("steps", "?")
        arch = f", {meta['arch']} critic" if meta.get("arch", "mlp") != "mlp" else ""
        extra = meta.get("extra") or {}
        if extra.get("trained_on") == "logged physical removals":
            start = Path(str(extra.get("fine_tuned_from", "?"))).name
            return (f"`{path.name}` (fine-tuned from `{start}` on {extra.get('removals', '?')} logged physical "
                    f"removals of {extra.get('episodes', '?')} episodes, {steps} epochs{feats}{arch}{digest})")
        if extra.get("trained_on") == "dense labels":
            return (f"`{path.name}` (trained on {extra.get('labels', '?')} dense {mode}-removal labels, "
                    f"{steps} epochs{feats}{arch or ', mlp critic'}{digest})")
        return f"`{path.name}` (trained on {mode} removals, {steps} steps{feats}{arch}{digest})"

    from policies.registry import READS_CRITIC

    parts = []
    if any(p in cfg.policies for p in READS_CRITIC):
        if cfg.weights:
            parts.append("critic " + trained(resolve_weights(cfg.weights), cfg.weights_sha256))
        else:  # runs from before the file was recorded in config.json: say so, never guess today's default
            parts.append(f"critic: the shipped default for {cfg.mode} removals when the run was made "
                         "(not recorded in config.json)")
    if "sac_her" in cfg.policies:
        parts.append("SAC+HER actor " + trained(HER_SHIPPED))
    return ("Weights: " + "; ".join(parts) + ".\n\n") if parts else ""


def _reuse_line(records: list[dict[str, Any]]) -> str:
    """Which policies' trials came from an earlier run (``clutternav eval --reuse``), and the check."""
    reused: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in records:
        if r.get("reused_from"):
            reused.setdefault((str(r["reused_from"]), str(r["policy"])), []).append(r)
    if not reused:
        return ""
    parts = [f"{LABELS.get(p, p)} {len(rs)} from `{src}` ({sum(bool(r.get('reuse_checked')) for r in rs)} re-run "
             "and equal)" for (src, p), rs in sorted(reused.items())]
    return ("Reused trials (policies that do not read the critic, same settings and seeds): "
            + "; ".join(parts) + ".\n\n")


def intervals(rows: list[dict[str, Any]]) -> str:
    """The intervals table: per scenario and policy the means with their 95 % bootstrap
    intervals and the paired Wilcoxon p-values against each reference policy present.

    :param rows: `policies.evaluation.aggregate`'s rows (``removals_ci95``, ``vs_<reference>``).
    :returns: markdown, a sentence and the table (no heading).
    """
    out = io.StringIO()
    w = out.write
    refs = [p for p in PAIRED_REFERENCES if any(r["policy"] == p for r in rows)] or ["clutternav"]
    names = " and ".join(LABELS.get(p, p) for p in refs)
    w("Means with 95 % bootstrap intervals (2 000 resamples, seeded); p: two-sided Wilcoxon signed-rank test "
      f"of the policy against {names} on the same scenario seeds (removals where both reached the target, "
      "disturbance on every seed), – below 6 pairs.\n\n")
    head = "".join(f" p removals vs {LABELS.get(p, p)} |" for p in refs)
    head_d = "".join(f" p disturbance vs {LABELS.get(p, p)} |" for p in refs)
    w(f"| scenario | policy | removals [95 % CI] |{head} disturbance, m [95 % CI] |{head_d}\n")
    w("|---|---|---|" + "---|" * len(refs) + "---|" + "---|" * len(refs) + "\n")
    for r in rows:
        def p_of(ref: str, k: str, r: dict[str, Any] = r) -> str:
            vs = r.get(f"vs_{ref}", {})
            v = vs.get(k, {}).get("p_value", math.nan)
            return f"{v:.3g} ({vs[k]['pairs']} pairs)" if math.isfinite(v) else "–"

        rc, dc = r.get("removals_ci95", (math.nan, math.nan)), r.get("disturbance_ci95", (math.nan, math.nan))
        pr = "".join(f" {p_of(ref, 'removals')} |" for ref in refs)
        pd = "".join(f" {p_of(ref, 'disturbance')} |" for ref in refs)
        w(f"| {r['scenario']} | {LABELS.get(r['policy'], r['policy'])} | {_ci(r['removals_mean'], rc, 2)} |{pr} "
          f"{_ci(r['disturbance_mean_m'], dc, 3)} |{pd}\n")
    return out.getvalue()


def markdown(rows: list[dict[str, Any]], cfg: EvalConfig, command: str, failed: int,
             records: list[dict[str, Any]] | None = None) -> str:
    out = io.StringIO()
    w = out.write
    w(f"# Evaluation: {cfg.mode} removals, {cfg.source} observations\n\n")
    w(f"Command: `{command}`\n\n")
    offered = "the objects the removal skill can grasp" if cfg.feasibility else "every object (graspable or not)"
    w(f"Policies are offered {offered}. ")
    w(
        f"Trials per cell: {cfg.trials}; scenario seeds {cfg.seed0}..{cfg.seed0 + cfg.trials - 1} (the same for every "
        f"policy); step cap {cfg.max_steps}; crashed trials: {failed}.\n\n"
    )
    if cfg.mode == "physical":
        push = f"pushes of {cfg.push_length * 100:g} cm when nothing is graspable" if cfg.push else "no pushes"
        pred = (f"predict-before-act on the {cfg.predict} best candidates ({cfg.predict_mode})" if cfg.predict
                else "no prediction")
        ext = ("an extended grasp search where the default finds none" if cfg.extended_search
               else "no extended grasp search")
        w(f"Removal skill: guarded descent stopping at {cfg.contact_force:g} N, {push}, {ext}, {pred}. "
          "Episodes end when the target is out, the pile is empty, nothing can be tried (stuck), or at the cap.\n\n")
    w(_weights_line(cfg))
    w(_reuse_line(records or []))
    for title, key, paper, digits in (
        ("Removals to reach the target (mean ± std over trials that reached it)", "removals", PAPER_REMOVALS, 2),
        ("Disturbance: sum of D_total over the episode, m (mean ± std)", "disturbance", PAPER_DISTURBANCE, 3),
    ):
        w(f"## {title}\n\n")
        w("| scenario | " + " | ".join(LABELS.get(p, p) for p in cfg.policies) + " |\n")
        w("|---" * (len(cfg.policies) + 1) + "|\n")
        for s in cfg.scenarios:
            cells = []
            for p in cfg.policies:
                r = next(r for r in rows if r["scenario"] == s and r["policy"] == p)
                m = r["removals_mean"] if key == "removals" else r["disturbance_mean_m"]
                sd = r["removals_std"] if key == "removals" else r["disturbance_std_m"]
                cell = _pm(m, sd, digits)
                if s in paper and p in paper[s]:
                    pm, ps = paper[s][p]
                    cell += f" (paper {pm:g} ± {ps:g})"
                cells.append(cell)
            w(f"| {s} | " + " | ".join(cells) + " |\n")
        w("\n")
    hw = [s for s in cfg.scenarios if s in PAPER_HARDWARE]
    if hw:
        w("## The paper's hardware settings: removals and objects moved beyond 5 cm\n\n")
        w("| scenario | policy | removals | moved > 5 cm | paper (real UR5e + 3F) |\n|---|---|---|---|---|\n")
        for r in rows:
            if r["scenario"] in hw:
                pm, pf = PAPER_HARDWARE[r["scenario"]]
                w(f"| {r['scenario']} | {LABELS.get(r['policy'], r['policy'])} | "
                  f"{_pm(r['removals_mean'], r['removals_std'], 2)} | {r.get('moved_far_mean', math.nan):.2f} | "
                  f"{pm:g} removals, {pf:g} moved |\n")
        w("\n")
    w("## Intervals and paired tests\n\n")
    w(intervals(rows))
    w("\n")
    w("## Success, grasping and time\n\n")
    w("| scenario | policy | target reached | stuck / capped | grasp success | failures | pushes | prediction "
      "match | episode wall time, s | simulated, s |\n")
    w("|---|---|---|---|---|---|---|---|---|---|\n")
    for r in rows:
        fails = ", ".join(f"{k} {v}" for k, v in sorted(r["failures"].items())) or "none"
        match = r.get("prediction_match_rate", math.nan)
        pred = f"{match:.0%} of {r.get('predictions', 0)}" if math.isfinite(match) else "–"
        w(
            f"| {r['scenario']} | {LABELS.get(r['policy'], r['policy'])} | {r['success_rate']:.0%} | "
            f"{r.get('stuck', 0)} / {r.get('capped', 0)} | {r['grasp_success_rate']:.0%} | {fails} | "
            f"{r.get('pushes', 0)} | {pred} | {r['episode_time_mean_s']:.2f} | {r['sim_time_mean_s']:.1f} |\n"
        )
    w(by_kind_table(rows))
    w(
        "\nPaper numbers: Tables I–II (cuboids, 100 trials) and III–IV (YCB, 50 trials; Blue Moon bottle ~ "
        "mustard_bottle, soap ~ foam_brick) of the ClutterNav paper: PyBullet, deletion removals of any object, "
        "ground-truth boxes. Ours: MuJoCo twin, this run.\n"
    )
    return out.getvalue()


def by_kind_table(rows: list[dict[str, Any]]) -> str:
    """Grasp success per object kind (the share of attempts on objects of that kind that removed
    the object, and the attempts), when the records have it; empty otherwise."""
    kinds = sorted({k for r in rows for k in r.get("by_kind", {})})
    if not kinds:
        return ""
    out = ["\n## Grasp success per object kind\n\n",
           "Attempts on objects of each kind (the target and every other object) and the share that removed "
           "the object, over the trials that record it.\n\n",
           "| scenario | policy | " + " | ".join(kinds) + " | trials |\n", "|---" * (len(kinds) + 3) + "|\n"]
    for r in rows:
        tally = r.get("by_kind", {})
        cells = [f"{t['removed'] / t['attempts']:.0%} of {t['attempts']}" if (t := tally.get(k)) and t["attempts"]
                 else "–" for k in kinds]
        out.append(f"| {r['scenario']} | {LABELS.get(r['policy'], r['policy'])} | " + " | ".join(cells)
                   + f" | {r.get('by_kind_trials', 0)} |\n")
    return "".join(out)


def _error_bars(rows: list[dict[str, Any]], key: str, ci: bool) -> Any:
    """Error bars of one bar series: ± std, or the 95 % bootstrap interval about the mean
    (``[[mean − lo], [hi − mean]]``, 0 where the interval is undefined)."""
    mean_key, std_key, ci_key = {"removals": ("removals_mean", "removals_std", "removals_ci95"),
                                 "disturbance": ("disturbance_mean_m", "disturbance_std_m", "disturbance_ci95")}[key]
    if not ci:
        return [r[std_key] for r in rows]
    lo_hi = [r.get(ci_key, (math.nan, math.nan)) for r in rows]
    return [[max(r[mean_key] - lo, 0.0) if math.isfinite(lo) else 0.0 for r, (lo, _) in zip(rows, lo_hi, strict=True)],
            [max(hi - r[mean_key], 0.0) if math.isfinite(hi) else 0.0 for r, (_, hi) in zip(rows, lo_hi, strict=True)]]


def plot(rows: list[dict[str, Any]], cfg: EvalConfig, png: Path, ci: bool = False) -> None:
    """Bar charts of removals and disturbance per scenario (groups) and policy (bars).

    :param rows: `policies.evaluation.aggregate`'s rows.
    :param cfg: the run's configuration (scenarios, policies, mode, source, trials).
    :param png: the file written (atomically); no time stamp or version in it, so the same rows
        give the same bytes with the same matplotlib.
    :param ci: error bars at the 95 % bootstrap intervals instead of ± std.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    width = 0.8 / max(len(cfg.policies), 1)
    x = np.arange(len(cfg.scenarios))
    for k, p in enumerate(cfg.policies):
        rs = [next(r for r in rows if r["scenario"] == s and r["policy"] == p) for s in cfg.scenarios]
        for ax, key, mean_key in ((axes[0], "removals", "removals_mean"),
                                  (axes[1], "disturbance", "disturbance_mean_m")):
            ax.bar(x + k * width, [r[mean_key] for r in rs], width, yerr=_error_bars(rs, key, ci),
                   label=LABELS.get(p, p), capsize=2)
    bars = "95 % bootstrap intervals" if ci else "± std"
    for ax, t in ((axes[0], f"removals to reach the target ({bars})"), (axes[1], f"disturbance, m ({bars})")):
        ax.set_xticks(x + width * (len(cfg.policies) - 1) / 2, cfg.scenarios)
        ax.set_title(t, fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{cfg.mode} removals, {cfg.source} observations, {cfg.trials} trials per cell")
    fig.tight_layout()
    with atomic_path(png) as tmp:
        fig.savefig(tmp, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)


def write_all(
    out_dir: Path, records: list[dict[str, Any]], rows: list[dict[str, Any]], cfg: EvalConfig, command: str
) -> dict[str, str]:
    out_dir.mkdir(parents=True, exist_ok=True)
    failed = sum(1 for r in records if r.get("error"))
    files = {}
    with atomic_path(out_dir / "results.json") as tmp:
        tmp.write_text(
            json.dumps(
                {"config": cfg.__dict__, "command": command, "results": rows, "trials": records}, indent=1, default=list
            )
        )
    files["json"] = str(out_dir / "results.json")
    with atomic_path(out_dir / "results.csv") as tmp, tmp.open("w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=CSV_FIELDS, extrasaction="ignore")
        wr.writeheader()
        wr.writerows(rows)
    files["csv"] = str(out_dir / "results.csv")
    with atomic_path(out_dir / "results.md") as tmp:
        tmp.write_text(markdown(rows, cfg, command, failed, records))
    files["md"] = str(out_dir / "results.md")
    plot(rows, cfg, out_dir / "results.png")
    files["png"] = str(out_dir / "results.png")
    return files

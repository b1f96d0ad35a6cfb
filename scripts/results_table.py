"""Print the compact tables of one evaluation folder (`results.json` of `clutternav eval`), as in the README.

    python scripts/results_table.py results/physical

Rows are scenarios, columns policies. Removals are mean ± std over the trials that reached the target, with
"(k/n)" when not every trial did; disturbance is mean ± std over every trial. The last block gives
ClutterNav's removals and disturbance as ratios of the conservative policy's (the paper's headline).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from policies.eval_files import read_results
from twin.errors import DataError

LABELS = {"clutternav": "ClutterNav", "clutternav_exposure": "ClutterNav-E", "random": "Random",
          "conservative": "Conservative", "sac_her": "SAC+HER (deletion-trained)", "geometric": "Geometric",
          "oracle": "Oracle", "lookahead": "Lookahead"}


def _cell(r: dict[str, Any], key: str, digits: int) -> str:
    m, s = r[f"{key}_mean" if key == "removals" else "disturbance_mean_m"], r[
        f"{key}_std" if key == "removals" else "disturbance_std_m"]
    if not math.isfinite(m):
        return f"– (0/{r['trials']})"
    cell = f"{m:.{digits}f} ± {s:.{digits}f}"
    reached = round(r["success_rate"] * r["trials"])
    if key == "removals" and reached < r["trials"]:
        cell += f" ({reached}/{r['trials']})"
    return cell


RATIO_PAIRS = (("clutternav_exposure", "geometric"), ("clutternav", "conservative"))  # the first both present


def _ratio_pair(pols: list[str]) -> tuple[str, str]:
    return next((pair for pair in RATIO_PAIRS if set(pair) <= set(pols)), RATIO_PAIRS[-1])


def _ratio(by: dict[tuple[str, str], dict[str, Any]], pols: list[str], s: str) -> str:
    num, den = _ratio_pair(pols)
    if num not in pols or den not in pols:
        return "–"
    c, k = by[(s, num)], by[(s, den)]
    if not (k["removals_mean"] and math.isfinite(c["removals_mean"]) and math.isfinite(k["removals_mean"])):
        return "–"
    return (f"{c['removals_mean'] / k['removals_mean']:.2f}×, "
            f"{c['disturbance_mean_m'] / max(k['disturbance_mean_m'], 1e-9):.2f}×")


def merged(datas: list[dict[str, Any]]) -> dict[str, Any]:
    """Several folders of the same policies as one table (their scenarios one after another)."""
    pols = datas[0]["config"]["policies"]
    for d in datas[1:]:
        if d["config"]["policies"] != pols:
            raise ValueError(f"folders hold different policies: {pols} and {d['config']['policies']}")
    scens = [s for d in datas for s in d["config"]["scenarios"]]
    return {"config": {"policies": pols, "scenarios": scens}, "results": [r for d in datas for r in d["results"]]}


def tables(data: dict[str, Any]) -> str:
    cfg, rows = data["config"], data["results"]
    pols, scens = cfg["policies"], cfg["scenarios"]
    by = {(r["scenario"], r["policy"]): r for r in rows}
    out = ["| scenario | " + " | ".join(LABELS.get(p, p) for p in pols) + " |", "|---" * (len(pols) + 1) + "|"]
    for key, digits, title in (("removals", 2, None), ("disturbance", 3, "*disturbance, m*")):
        if title:
            out.append(f"| {title} |" + " |" * len(pols))
        for s in scens:
            out.append(f"| {s} | " + " | ".join(_cell(by[(s, p)], key, digits) for p in pols) + " |")
    out.append("")
    num, den = _ratio_pair(pols)
    out.append("| scenario | target reached | grasp success | stuck / capped | "
               f"{LABELS[num]} ÷ {LABELS[den]}: removals, disturbance |")
    out.append("|---|---|---|---|---|")
    for s in scens:
        rs = [by[(s, p)] for p in pols]
        reach = "/".join(f"{r['success_rate']:.0%}" for r in rs)
        grasp = "/".join(f"{r['grasp_success_rate']:.0%}" for r in rs)
        stuck = "/".join(f"{r.get('stuck', 0)}+{r.get('capped', 0)}" for r in rs)
        out.append(f"| {s} | {reach} | {grasp} | {stuck} | {_ratio(by, pols, s)} |")
    out.append("")
    out.append("(per policy, in the column order above)")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path, nargs="+",
                    help="evaluation --out folders holding results.json (several: one table, same policies)")
    a = ap.parse_args(argv)
    datas = []
    for folder in a.folder:
        path = folder / "results.json"
        if not path.is_file():
            print(f"error: {path} does not exist (run clutternav eval --out {folder} first)", file=sys.stderr)
            return 2
        try:
            datas.append(read_results(path))  # policies.eval_files.RESULTS_SCHEMA: a doctored file is one line
        except DataError as exc:
            print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
            return 2
    try:
        data = merged(datas)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from twin.stdout import print_text

    print_text(tables(data))  # a closed pipe (| head) exits quietly
    return 0


if __name__ == "__main__":
    sys.exit(main())

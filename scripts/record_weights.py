"""Record in old results folders which critic file made them (runs from before config.json did).

For every ``results/*/config.json`` without ``weights_sha256`` and with a policy that reads the
critic, the critic it names (``weights``, or for ``weights: null`` the one its ``results.md``
names: "Weights: critic `NAME.pt`") is taken, provided that file's last change in git is older
than the folder's first ``trials.jsonl`` commit (so the file is the one the run loaded);
``weights`` and ``weights_sha256`` are then written into ``config.json``.
Nothing is guessed: a folder that does not name its critic, or whose critic changed after it,
is reported and left alone. ``--dry-run`` only prints.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
READS_CRITIC = {"clutternav", "conservative", "clutternav_exposure"}


def _first_commit_time(path: Path) -> int | None:
    out = subprocess.run(["git", "-C", str(ROOT), "log", "--format=%ct", "--", str(path)], capture_output=True,
                         text=True, check=False).stdout.split()
    return int(out[-1]) if out else None


def _last_commit_time(path: Path) -> int | None:
    out = subprocess.run(["git", "-C", str(ROOT), "log", "-1", "--format=%ct", "--", str(path)], capture_output=True,
                         text=True, check=False).stdout.split()
    return int(out[0]) if out else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dry-run", action="store_true")
    args = ap.parse_args()
    import hashlib

    for cfg_path in sorted((ROOT / "results").glob("*/config.json")):
        folder = cfg_path.parent
        cfg = json.loads(cfg_path.read_text())
        if cfg.get("weights_sha256") or not READS_CRITIC & set(cfg.get("policies", [])):
            continue
        if cfg.get("weights"):
            weights = ROOT / cfg["weights"]
        else:
            md = (folder / "results.md").read_text() if (folder / "results.md").exists() else ""
            m = re.search(r"Weights: critic `([^`]+\.pt)`", md)
            if not m:
                print(f"{folder.name}: names no critic in results.md; left alone")
                continue
            weights = ROOT / "policies" / "weights" / m.group(1)
        changed, ran = _last_commit_time(weights), _first_commit_time(folder / "trials.jsonl")
        if changed is None or ran is None or changed > ran:
            print(f"{folder.name}: {weights.name} changed after the run (or is not in git); left alone")
            continue
        sha = hashlib.sha256(weights.read_bytes()).hexdigest()
        print(f"{folder.name}: weights {weights.relative_to(ROOT)} (SHA-256 {sha[:12]}…)")
        if not args.dry_run:
            cfg.update(weights=str(weights.relative_to(ROOT)), weights_sha256=sha)
            cfg_path.write_text(json.dumps(cfg, indent=2) + "\n")


if __name__ == "__main__":
    main()

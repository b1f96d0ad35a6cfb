"""Dataset size per episode and export time (`clutternav dataset export`), on a dataset folder.

    python benchmarks/bench_dataset.py runs/sim_to_real/collect [--repeat 3] [--json]

Prints the dataset's bytes per episode and per frame (and per part: Parquet data, MP4, replay
sidecars, the rest), and the wall time of an export of the whole dataset into a new folder (read
every episode back, decode the video, write Parquet, MP4 and metadata), best of ``--repeat``,
per episode and per frame.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    from twin.dataset.reader import open_dataset, read_episodes
    from twin.dataset.writer import write_dataset

    root = Path(args.dataset)
    ds = open_dataset(root)
    parts = {"data": "data", "video": "videos", "sidecars": "meta/clutternav/sim"}
    size = {k: sum(p.stat().st_size for p in (root / v).rglob("*") if p.is_file()) for k, v in parts.items()}
    total = sum(p.stat().st_size for p in root.rglob("*") if p.is_file())
    size["other"] = total - sum(size.values())
    n_ep, n_fr = ds.info["total_episodes"], ds.info["total_frames"]
    times = []
    for _ in range(args.repeat):
        tmp = Path(tempfile.mkdtemp())
        t0 = time.perf_counter()
        write_dataset(read_episodes(open_dataset(root)), tmp / "out")
        times.append(time.perf_counter() - t0)
        shutil.rmtree(tmp)
    best = min(times)
    out = {"dataset": str(root), "episodes": n_ep, "frames": n_fr, "bytes": total,
           "bytes_per_episode": round(total / n_ep), "bytes_per_frame": round(total / n_fr),
           "parts_bytes_per_episode": {k: round(v / n_ep) for k, v in size.items()},
           "export_s": round(best, 3), "export_ms_per_episode": round(1000 * best / n_ep, 1),
           "export_ms_per_frame": round(1000 * best / n_fr, 2)}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{n_ep} episodes, {n_fr} frames, {total / 1e6:.2f} MB: {out['bytes_per_episode'] / 1e3:.0f} kB per "
              f"episode ({', '.join(f'{k} {v / 1e3:.0f} kB' for k, v in out['parts_bytes_per_episode'].items())}), "
              f"{out['bytes_per_frame'] / 1e3:.1f} kB per frame")
        print(f"export (read back + write): {best:.2f} s, best of {args.repeat}: {out['export_ms_per_episode']:.0f} ms "
              f"per episode, {out['export_ms_per_frame']:.1f} ms per frame")


if __name__ == "__main__":
    main()

"""The label dataset on disk: a versioned folder of shards, one per labelled task.

Layout (format `FORMAT`, label version `twin.rl.labels.LABEL_VERSION`)::

    DIR/manifest.json          format, label version, n_max, the columns of every feature set,
                               the generation config (scenarios, scenes, depth, behaviours,
                               skill settings) and the code commit that started the run
    DIR/shards/<key>.npz       the arrays of one task (`twin.rl.labels.Labeller.label_task`):
                               per state (S,), per slot (S, n_max, ...), ``obs_<set>`` (S, n_max, F+1)
    DIR/shards/<key>.json      the task, its counts, the code commit, wall time and the
                               SHA-256 of the .npz — written last: a shard without it, or whose
                               .npz does not hash to it, does not exist (an interrupted write)

Every file is written to a temporary file and renamed. `read_labels` checks everything it reads
and names the file and the field that is wrong (`UsageError`; the manifest's fields through
`MANIFEST_SCHEMA`, a `DataError`): the format and label version,
the feature set asked for, shapes against ``n_max``, finite numbers, reason codes, and each
shard's hash (a truncated or doctored shard is refused, never half-read).
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from twin.errors import DataError, UsageError
from twin.io import atomic_path
from twin.rl.features import FEATURE_SETS
from twin.rl.labels import LABEL_VERSION, REASONS, SLOT_FIELDS, STATE_FIELDS, LabelTask
from twin.schema import Bad, Schema, dict_of, integer, list_of, read_json, text

FORMAT = "clutternav-labels/1"
MANIFEST = "manifest.json"


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _read_json(path: Path) -> dict[str, Any]:
    """A shard's sidecar: a JSON object (`twin.schema.read_json`: a regular file, UTF-8, JSON)."""
    if not path.exists():
        raise UsageError(f"labels: {path} does not exist")
    data = read_json(path)
    if not isinstance(data, dict):
        raise DataError(f"labels: {path} must hold a JSON object, got {type(data).__name__}")
    return data


def _write_json(path: Path, data: dict[str, Any]) -> None:
    text = json.dumps(data, indent=2, sort_keys=True) + "\n"
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def manifest_for(config: dict[str, Any], n_max: int, code_commit: str) -> dict[str, Any]:
    return {"format": FORMAT, "label_version": LABEL_VERSION, "n_max": int(n_max),
            "feature_sets": {k: list(v) for k, v in FEATURE_SETS.items()}, "reasons": list(REASONS),
            "config": config, "code_commit": code_commit}


def open_store(root: Path, config: dict[str, Any], n_max: int, code_commit: str) -> dict[str, Any]:
    """Create ``root`` with its manifest, or check that an existing one holds labels of the same
    config (resuming an interrupted run); returns the manifest."""
    path = root / MANIFEST
    if path.exists():
        have = check_manifest(root)
        if have["config"] != config or have["n_max"] != n_max:
            raise UsageError(f"labels: {root} holds labels of another configuration "
                             f"({json.dumps(have['config'], sort_keys=True)[:200]}); use another --out")
        return have
    (root / "shards").mkdir(parents=True, exist_ok=True)
    manifest = manifest_for(config, n_max, code_commit)
    _write_json(path, manifest)
    return manifest


def _label_version(v: Any) -> int:
    if isinstance(v, bool) or v != LABEL_VERSION:
        raise Bad(f"is {str(v)[:40]!r}: this code reads label version {LABEL_VERSION} (regenerate the labels)")
    return LABEL_VERSION


def _reasons(v: Any) -> tuple[str, ...]:
    got = list_of(text())(v)
    if list(got) != list(REASONS):
        raise Bad(f"holds reason codes {list(got)[:12]} that differ from this code's {list(REASONS)}"[:300])
    return got


# The manifest's fields (`twin.schema`): another format or label version, an unknown, missing or
# mistyped field is one line naming the file and the field.
MANIFEST_SCHEMA = Schema("labels manifest", {
    "format": text((FORMAT,)), "label_version": _label_version, "n_max": integer(1, 1000),
    "feature_sets": dict_of(list_of(text(non_empty=True))), "reasons": _reasons, "config": dict_of(),
    "code_commit": text(),
}, required=frozenset({"format", "label_version", "n_max", "feature_sets", "reasons", "config"}))


def check_manifest(root: Path) -> dict[str, Any]:
    """The manifest of ``root``, checked (`MANIFEST_SCHEMA`): format, label version, feature sets;
    lists as lists."""
    if not root.is_dir():
        raise UsageError(f"labels: {root} is not a folder" if root.exists() else f"labels: {root} does not exist")
    path = root / MANIFEST
    if not path.exists():
        raise UsageError(f"labels: {path} does not exist")
    m = MANIFEST_SCHEMA.read(read_json(path), f"labels: {path}")
    m["feature_sets"] = {k: list(v) for k, v in m["feature_sets"].items()}
    m["reasons"] = list(m["reasons"])
    return m


def write_shard(root: Path, task: LabelTask, arrays: dict[str, np.ndarray], extra: dict[str, Any]) -> Path:
    """Write one task's arrays (.npz) and then its sidecar (.json, with the hash)."""
    shard = root / "shards" / f"{task.key}.npz"
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]
    with atomic_path(shard) as tmp:
        tmp.write_bytes(buf.getvalue())
    labelled = arrays.get("labelled")
    meta = {"task": asdict(task), "states": len(arrays.get("step", [])),
            "labels": int(labelled.sum()) if labelled is not None else 0, "sha256": _sha256(shard), **extra}
    _write_json(shard.with_suffix(".json"), meta)
    return shard


def done_keys(root: Path) -> set[str]:
    """Keys of the complete shards (sidecar present and the .npz hashing to it)."""
    out = set()
    for side in sorted((root / "shards").glob("*.json")):
        try:
            meta = json.loads(side.read_text(encoding="utf-8"))
            if isinstance(meta, dict) and _sha256(side.with_suffix(".npz")) == meta.get("sha256"):
                out.add(side.stem)
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            continue
    return out


@dataclass
class LabelSet:
    """Labels of one feature set, concatenated over shards and states (N states).

    ``obs`` (N, n_max, F+1) float32; ``labelled``, ``graspable``, ``success``, ``valid`` (N, n_max)
    bool; ``reward`` (N, n_max): −O_d − 0.1·D_total − penalty on failure, 0 where not labelled;
    ``progress`` (N, n_max): the target's occlusion before minus after the removal, plus one for
    taking the target itself (the removals still needed drop by one);
    ``target_slot`` (N,); ``scene`` (N,) an integer per task (split by scene, never by state);
    ``scenario`` (N,) names; ``pos``, ``size`` (N, n_max, 3) m and ``quat`` (N, n_max, 4): the true
    boxes."""

    obs: np.ndarray
    valid: np.ndarray
    graspable: np.ndarray
    labelled: np.ndarray
    success: np.ndarray
    reward: np.ndarray
    progress: np.ndarray
    target_slot: np.ndarray
    scene: np.ndarray
    scenario: np.ndarray
    pos: np.ndarray
    size: np.ndarray
    quat: np.ndarray
    files: list[str]

    def __len__(self) -> int:
        return len(self.obs)

    def subset(self, keep: np.ndarray) -> LabelSet:
        return LabelSet(**{k: (v[keep] if isinstance(v, np.ndarray) else v) for k, v in vars(self).items()})


def _load_npz(path: Path, sha: str) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise UsageError(f"labels: {path} is missing (its sidecar {path.with_suffix('.json').name} names it)")
    if _sha256(path) != sha:
        raise UsageError(f"labels: {path} does not match the SHA-256 in its sidecar (truncated or changed)")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise UsageError(f"labels: {path} is not a readable .npz ({type(exc).__name__})") from None


def _check_arrays(path: Path, a: dict[str, np.ndarray], n_max: int, cols: int, feature_set: str) -> None:
    need = (*STATE_FIELDS, *SLOT_FIELDS, f"obs_{feature_set}")
    missing = [k for k in need if k not in a]
    if missing:
        raise UsageError(f"labels: {path}: missing field(s) {', '.join(missing)}")
    s = len(a["step"])
    for k in STATE_FIELDS:
        if a[k].shape != (s,):
            raise UsageError(f"labels: {path}: field {k!r} has shape {a[k].shape}, expected ({s},)")
    for k in SLOT_FIELDS:
        if a[k].shape[:2] != (s, n_max):
            raise UsageError(f"labels: {path}: field {k!r} has shape {a[k].shape}, expected ({s}, {n_max}, ...)")
    if a[f"obs_{feature_set}"].shape != (s, n_max, cols):
        raise UsageError(f"labels: {path}: obs_{feature_set} has shape {a[f'obs_{feature_set}'].shape}, expected "
                         f"({s}, {n_max}, {cols}): labels of another feature set or n_max")
    for k, v in a.items():
        if v.dtype.kind == "f" and not np.all(np.isfinite(v)):
            raise UsageError(f"labels: {path}: field {k!r} holds NaN or infinite values")
    if a["reason"].size and (a["reason"].min() < 0 or a["reason"].max() >= len(REASONS)):
        raise UsageError(f"labels: {path}: field 'reason' holds codes outside 0..{len(REASONS) - 1}")
    if np.any(a["labelled"] & ~a["graspable"]) or np.any(a["labelled"] & ~a["valid"]):
        raise UsageError(f"labels: {path}: a labelled slot is not a valid, graspable object")


def read_labels(roots: list[Path], feature_set: str, failure_penalty: float = 1.0,
                weight: float = 0.1) -> LabelSet:
    """Every complete shard of every folder in ``roots``, checked (see the module docstring)."""
    if feature_set not in FEATURE_SETS:
        raise UsageError(f"unknown feature set {feature_set!r}; allowed: {', '.join(FEATURE_SETS)}")
    cols = len(FEATURE_SETS[feature_set]) + 1
    parts: list[dict[str, np.ndarray]] = []
    files: list[str] = []
    scene_ids: list[np.ndarray] = []
    names: list[np.ndarray] = []
    n_max = None
    for root in roots:
        m = check_manifest(root)
        if list(m["feature_sets"].get(feature_set, [])) != list(FEATURE_SETS[feature_set]):
            raise UsageError(f"labels: {root / MANIFEST}: its {feature_set!r} columns differ from this code's "
                             f"(labels of another feature set version)")
        if n_max is not None and m["n_max"] != n_max:
            raise UsageError(f"labels: {root} has n_max {m['n_max']}, the others {n_max}")
        n_max = int(m["n_max"])
        sides = sorted((root / "shards").glob("*.json")) if (root / "shards").is_dir() else []
        if not sides:
            raise UsageError(f"labels: {root} holds no shards (empty, or the run wrote none yet)")
        for side in sides:
            meta = _read_json(side)
            if not isinstance(meta.get("sha256"), str) or not isinstance(meta.get("task"), dict):
                raise UsageError(f"labels: {side}: field 'sha256' or 'task' missing")
            a = _load_npz(side.with_suffix(".npz"), meta["sha256"])
            _check_arrays(side.with_suffix(".npz"), a, n_max, cols, feature_set)
            parts.append(a)
            files.append(str(side.with_suffix(".npz")))
            s = len(a["step"])
            scene_ids.append(np.full(s, len(files) - 1))
            names.append(np.full(s, str(meta["task"].get("scenario", "?"))))
    cat = {k: np.concatenate([p[k] for p in parts]) for k in (*STATE_FIELDS, *SLOT_FIELDS, f"obs_{feature_set}")}
    fail = cat["labelled"] & ~cat["success"]
    reward = np.where(cat["labelled"], -cat["moved"] - weight * cat["disturbance"] - failure_penalty * fail, 0.0)
    # removing the target itself is the last step of all: one unit of progress (its occlusion after is 0
    # whether it was graspable or taken, so the taking is counted here)
    took = (np.arange(cat["labelled"].shape[1])[None, :] == cat["target_slot"][:, None]) & cat["success"]
    progress = np.where(cat["labelled"], cat["target_occlusion"][:, None] - cat["target_occlusion_after"] + took, 0)
    return LabelSet(obs=cat[f"obs_{feature_set}"].astype(np.float32), valid=cat["valid"], graspable=cat["graspable"],
                    labelled=cat["labelled"], success=cat["success"], reward=reward.astype(np.float32),
                    progress=progress.astype(np.float32), target_slot=cat["target_slot"].astype(int),
                    scene=np.concatenate(scene_ids), scenario=np.concatenate(names), pos=cat["pos"], size=cat["size"],
                    quat=cat["quat"], files=files)

"""Critic weights on disk: a small ``.pt`` file plus a human-readable ``.json`` beside it.

The ``.pt`` is self-contained: ``torch.save({"format", "metadata", "state_dict"})``, loaded with
``weights_only=True`` (no pickled code). The ``.json`` sidecar repeats the metadata for people
and READMEs; loading reads the ``.pt`` only. Both are written to a temp file and renamed.

Metadata: ``n_max``, ``n_features`` (F, without the mask column), ``feature_names``,
``arch`` (``mlp``, the paper's; ``set``, `policies.set_critic`) with ``arch_config`` (the
network's own settings), ``hidden`` and ``activation`` (the MLP's), ``command`` (the training
command), ``seed``, ``removal_mode`` (``delete`` or ``physical``), ``gamma``, ``steps`` and
free-form ``extra`` (the trainers put the wall time, the code commit, `code_commit`, and the
hash of the data trained on there). Files written before ``arch`` existed are MLPs.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch

from policies.critic import ACTIVATIONS, Critic, QCritic
from policies.set_critic import SetCritic
from twin.errors import DataError, UsageError
from twin.provenance import code_commit  # noqa: F401  (re-exported: the trainers record it)
from twin.schema import Schema, dict_of, integer, list_of, number, optional, text

FORMAT = "clutternav-critic/1"
SHIPPED_DIR = Path(__file__).resolve().parent / "weights"


@dataclass(frozen=True)
class CriticMeta:
    """What a critic was trained on and how; stored with its weights."""

    n_max: int
    n_features: int
    hidden: tuple[int, int] = (256, 256)
    activation: str = "relu"
    feature_names: tuple[str, ...] = ()
    command: str = ""
    seed: int | None = None
    removal_mode: str = "unknown"
    gamma: float = 0.0
    steps: int = 0
    extra: dict[str, Any] = field(default_factory=dict)
    arch: str = "mlp"
    arch_config: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        data = asdict(self)
        data["hidden"] = list(self.hidden)
        data["feature_names"] = list(self.feature_names)
        return data

    @staticmethod
    def from_json(data: Any, source: str) -> CriticMeta:
        """The metadata of a weights file checked against `META_SCHEMA` (`DataError` naming the
        file and the field)."""
        fields = META_SCHEMA.read(data, f"critic weights {source}: metadata")
        return CriticMeta(**fields)


_count = integer(1, 100000)
# The metadata's declared fields (the file's version is the blob's ``format``: `FORMAT`).
META_SCHEMA = Schema("critic metadata", {
    "n_max": _count, "n_features": _count, "hidden": list_of(_count, 2, 2),
    "activation": text(tuple(ACTIVATIONS)), "feature_names": list_of(text(non_empty=True)), "command": text(),
    "seed": optional(integer(0)), "removal_mode": text(("delete", "physical", "unknown")),
    "gamma": number(0.0, 1.0), "steps": integer(0), "extra": dict_of(), "arch": text(non_empty=True),
    "arch_config": dict_of(),
}, required=frozenset({"n_max", "n_features", "hidden"}))


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file (weights are recorded with it in every results folder)."""
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _atomic_write(path: Path, write: Any) -> None:
    from twin.io import atomic_path  # temp file beside, the umask's mode, renamed when complete

    with atomic_path(path) as tmp:
        write(tmp)


def _build_mlp(meta: CriticMeta) -> Critic:
    return Critic(meta.n_max, meta.n_features, meta.hidden, meta.activation)


def _build_set(meta: CriticMeta) -> SetCritic:
    cfg = meta.arch_config
    return SetCritic(meta.n_max, meta.n_features, int(cfg.get("d_model", 64)), int(cfg.get("heads", 4)),
                     int(cfg.get("layers", 2)), int(cfg.get("ff", 128)), bool(cfg.get("exposure", True)),
                     int(cfg.get("goal_dim", 0)), float(cfg.get("dropout", 0.0)))


# How a critic of each architecture is built from its metadata.
ARCHS: dict[str, Any] = {"mlp": _build_mlp, "set": _build_set}


def _shape_of(critic: QCritic) -> tuple[Any, ...]:
    return (critic.arch, critic.n_max, critic.n_features, critic.config())


def save_critic(path: str | Path, critic: QCritic, meta: CriticMeta) -> Path:
    """Write ``path`` (.pt) and ``path.with_suffix('.json')``; returns the .pt path."""
    path = Path(path)
    if path.suffix != ".pt":
        raise UsageError(f"critic weights file must end in .pt, got {path}")
    if _shape_of(ARCHS[meta.arch](meta)) != _shape_of(critic):
        raise UsageError(f"metadata ({meta.arch}, n_max {meta.n_max}, n_features {meta.n_features}, "
                         f"{meta.arch_config or meta.hidden}) does not match the critic {_shape_of(critic)}")
    if not all(bool(torch.isfinite(p).all()) for p in critic.parameters()):
        raise UsageError(f"critic weights {path}: the critic has NaN or infinite parameters; not written")
    from twin.io import atomic_files

    state = {k: v.detach().cpu().float().clone() for k, v in critic.state_dict().items()}  # type: ignore[attr-defined]
    blob = {"format": FORMAT, "metadata": meta.to_json(), "state_dict": state}
    text = json.dumps({"format": FORMAT, **meta.to_json()}, indent=2) + "\n"
    with atomic_files(path.parent) as stage:  # the pair as one set: a full disk leaves the old pair whole
        _atomic_write(stage / path.name, lambda tmp: torch.save(blob, tmp))
        _atomic_write(stage / path.with_suffix(".json").name, lambda tmp: Path(tmp).write_text(text))
    return path


def load_critic(
    path: str | Path,
    n_max: int | None = None,
    n_features: int | None = None,
    device: str = "cpu",
) -> tuple[Any, CriticMeta]:
    """Load and validate a critic (a `QCritic`: `Critic` or `SetCritic` by its ``arch``).
    ``n_max`` / ``n_features`` (F) are what the caller's observations have; a mismatch raises
    `UsageError` naming the file and both values; so do non-finite parameters."""
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"critic weights {path}: is a folder, expected a .pt file")
    if not path.is_file():
        raise UsageError(f"critic weights {path}: file not found (train one or pass another file)")
    try:
        blob = torch.load(path, map_location=device, weights_only=True)
    except Exception as exc:  # truncated / not a torch file
        why = type(exc).__name__
        raise DataError(f"critic weights {path}: unreadable or truncated ({why})") from None
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        found = f" (format {str(blob.get('format'))[:40]!r})" if isinstance(blob, dict) and "format" in blob else ""
        raise DataError(f"critic weights {path}: not a {FORMAT} file{found}")
    meta = CriticMeta.from_json(blob.get("metadata"), str(path))
    if n_max is not None and meta.n_max != n_max:
        raise UsageError(
            f"critic weights {path}: trained for n_max={meta.n_max}, observations have {n_max}"
        )
    if n_features is not None and meta.n_features != n_features:
        raise UsageError(
            f"critic weights {path}: trained for {meta.n_features} features per object, "
            f"observations have {n_features}"
        )
    if meta.arch not in ARCHS:
        raise UsageError(f"critic weights {path}: unknown architecture {meta.arch!r}; this code knows "
                         f"{', '.join(ARCHS)}")
    try:
        critic = ARCHS[meta.arch](meta)
        critic.load_state_dict(blob["state_dict"])
    except (KeyError, RuntimeError, TypeError, ValueError) as exc:
        raise UsageError(
            f"critic weights {path}: tensors do not match the metadata ({str(exc).splitlines()[0][:200]})"
        ) from None
    bad = [k for k, v in blob["state_dict"].items() if not bool(torch.isfinite(v).all())]
    if bad:
        raise UsageError(f"critic weights {path}: parameter {bad[0]} holds NaN or infinite values (unusable)")
    from twin.rl.features import feature_set_of

    critic.feature_set = feature_set_of(meta.feature_names)  # which columns it reads
    return critic.to(device).eval(), meta


# The default critic of each removal mode, chosen by held-out validation (`clutternav critic-eval`,
# results/critic/) and the evaluation headline (README, "Removability critic").
DEFAULT_CRITICS = {"delete": "critic_delete_extended.pt", "physical": "critic_physical_set.pt"}


REPO_ROOT = SHIPPED_DIR.parent.parent


def resolve_weights(path: str | Path) -> Path:
    """A weights path as recorded in a results folder: as given when it exists, else relative to
    the repository (results record shipped weights as ``policies/weights/NAME.pt``)."""
    p = Path(path)
    if p.exists() or p.is_absolute():
        return p
    return REPO_ROOT / p if (REPO_ROOT / p).exists() else p


def recorded_path(path: str | Path) -> str:
    """How a results folder records ``path``: relative to the repository when inside it."""
    p = Path(path).resolve()
    try:
        return str(p.relative_to(REPO_ROOT))
    except ValueError:
        return str(p)


def shipped_weights(mode: str) -> Path:
    """Path of the default shipped critic for a removal mode (``delete`` or ``physical``)."""
    if mode not in DEFAULT_CRITICS:
        raise UsageError(f"removal mode must be 'delete' or 'physical', got {mode!r}")
    return SHIPPED_DIR / DEFAULT_CRITICS[mode]

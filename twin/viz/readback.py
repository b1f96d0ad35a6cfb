"""Read a finished `.rrd` back with the Rerun SDK (`rerun.chunk.RrdReader`): which entities,
timelines and components it holds, and the body-pose series a `MujocoLogger` wrote.

Meant for tests and for commands that check a recording ("did this run log the robot?"), and
for `clutternav figures` (the decision steps a recording holds). Times on ``sim_time`` come back
in seconds; Rerun stores durations as int64 nanoseconds. `read_blueprint` lists the views of the
layout stored with the recording (kind, origin, name, eye), from its blueprint store.
"""

from __future__ import annotations

import os
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray
from rerun.chunk import RrdReader

from twin.errors import DataError, UsageError
from twin.viz.decision import DecisionStep
from twin.viz.mujoco_log import SIM_TIME


@dataclass
class PoseSeries:
    """Transform3D rows of one entity on ``sim_time``: ``t`` (K,) s, ``translation`` (K, 3) m,
    ``quat_xyzw`` (K, 4), sorted by time."""

    t: NDArray[np.float64]
    translation: NDArray[np.float64]
    quat_xyzw: NDArray[np.float64]


@dataclass
class RecordingContents:
    """What a recording holds. Entity paths are as Rerun prints them: ``/world/box_0``."""

    entities: set[str] = field(default_factory=set)
    timelines: set[str] = field(default_factory=set)
    static_components: dict[str, set[str]] = field(default_factory=lambda: defaultdict(set))
    temporal_components: dict[str, set[str]] = field(default_factory=lambda: defaultdict(set))
    application_id: str = ""
    _batches: dict[str, list[pa.RecordBatch]] = field(default_factory=lambda: defaultdict(list), repr=False)

    def components(self, entity: str) -> set[str]:
        """Every component (``"Boxes3D:half_sizes"``, ...) logged at ``entity``."""
        return self.static_components.get(entity, set()) | self.temporal_components.get(entity, set())

    def poses(self, entity: str) -> PoseSeries:
        """The time-stamped Transform3D rows of ``entity`` (static rows are not included)."""
        t: list[int] = []
        trans: list[list[float]] = []
        quat: list[list[float]] = []
        for rb in self._batches.get(entity, []):
            names = rb.schema.names
            if SIM_TIME not in names or "Transform3D:translation" not in names:
                continue
            times = rb.column(SIM_TIME).cast(pa.int64()).to_pylist()
            tr = rb.column("Transform3D:translation").to_pylist()
            qs = rb.column("Transform3D:quaternion").to_pylist()
            for ti, a, q in zip(times, tr, qs, strict=True):
                if ti is not None and a and q:
                    t.append(ti)
                    trans.append(a[0])
                    quat.append(q[0])
        order = np.argsort(np.asarray(t, dtype=np.int64), kind="stable")
        return PoseSeries(
            t=np.asarray(t, dtype=np.float64).reshape(-1)[order] * 1e-9,
            translation=np.asarray(trans, dtype=np.float64).reshape(-1, 3)[order],
            quat_xyzw=np.asarray(quat, dtype=np.float64).reshape(-1, 4)[order],
        )


    def positions(self, component: str) -> NDArray[np.float64]:
        """Every 3-vector logged as ``component`` (``"Boxes3D:centers"``, ``"Points3D:positions"``,
        ``"Transform3D:translation"``) at any entity, static or on a timeline, as (N, 3) m."""
        parts = []
        for batches in self._batches.values():
            for rb in batches:
                if component in rb.schema.names:
                    flat = rb.column(component).flatten().flatten()  # rows -> 3-vectors -> floats
                    parts.append(np.asarray(flat, dtype=np.float64).reshape(-1, 3))
        return np.concatenate(parts) if parts else np.zeros((0, 3))

    def scalars(self, entity: str, timeline: str) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """The ``Scalars`` rows of ``entity`` on ``timeline``: times (raw int64: ns for durations)
        and the first value of each row, sorted by time."""
        t: list[int] = []
        v: list[float] = []
        for rb in self._batches.get(entity, []):
            if timeline not in rb.schema.names or "Scalars:scalars" not in rb.schema.names:
                continue
            for ti, vi in zip(rb.column(timeline).cast(pa.int64()).to_pylist(),
                              rb.column("Scalars:scalars").to_pylist(), strict=True):
                if ti is not None and vi:
                    t.append(ti)
                    v.append(float(vi[0]))
        order = np.argsort(np.asarray(t, dtype=np.int64), kind="stable")
        return np.asarray(t, dtype=np.int64)[order], np.asarray(v, dtype=np.float64)[order]

    def scalar_table(self, root: str, names: list[str], timeline: str
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """What `twin.viz.log_scalar_table` wrote at ``root``: times (s) and values (N, len(names));
        None when a column is missing or the columns' times differ."""
        cols = [self.scalars(f"/{root.strip('/')}/{n}", timeline) for n in names]
        if not cols or any(len(ts) == 0 or not np.array_equal(ts, cols[0][0]) for ts, _ in cols):
            return None
        return cols[0][0].astype(np.float64) * 1e-9, np.column_stack([v for _, v in cols])

    def decision_steps(self) -> list[DecisionStep]:
        """The `DecisionStep` records of ``/decision/record`` (`twin.viz.log_decision`), by time."""
        rows: list[tuple[int, str]] = []
        for rb in self._batches.get("/decision/record", []):
            if "decision" not in rb.schema.names:
                continue
            times = rb.column(SIM_TIME).cast(pa.int64()).to_pylist() if SIM_TIME in rb.schema.names \
                else [0] * rb.num_rows
            for t, v in zip(times, rb.column("decision").to_pylist(), strict=True):
                if v:
                    rows.append((t or 0, v[0]))
        return [DecisionStep.from_json(text) for _, text in sorted(rows, key=lambda r: r[0])]


@dataclass(frozen=True)
class BlueprintView:
    """One view of a stored layout: ``kind`` (``"3D"``, ``"BarChart"``, ...), ``origin``, ``name``
    and, for 3-D views with eye controls, the eye ``position`` / ``look_target`` (m)."""

    kind: str
    origin: str
    name: str
    position: tuple[float, ...] | None = None
    look_target: tuple[float, ...] | None = None


def read_blueprint(path: str | os.PathLike[str]) -> list[BlueprintView]:
    """The views of the default blueprint stored in the ``.rrd`` at ``path`` ([] when none)."""
    reader = _open(path)
    views: dict[str, dict[str, object]] = defaultdict(dict)
    for store in reader.blueprints():
        for chunk in reader.stream(store=store):
            e, rb = chunk.entity_path, chunk.to_record_batch()
            vals = {n.split(":")[1]: rb.column(n).to_pylist()[-1] for n in rb.schema.names if ":" in n}
            if e.startswith("/view/") and e.count("/") == 2:
                views[e].update(vals)
            elif e.startswith("/view/") and e.endswith("/EyeControls3D"):
                views[e.rsplit("/", 1)[0]].update({f"eye_{k}": v for k, v in vals.items()})

    def first(v: object) -> object:
        return v[0] if isinstance(v, list) and v else v

    def vec(v: object) -> tuple[float, ...] | None:
        x = first(v)
        return tuple(float(c) for c in x) if isinstance(x, list) else None  # type: ignore[union-attr]

    return [BlueprintView(str(first(v.get("class_identifier"))), str(first(v.get("space_origin"))),
                          str(first(v.get("display_name", "")) or ""), vec(v.get("eye_position")),
                          vec(v.get("eye_look_target"))) for v in views.values()]


def read_recording(path: str | os.PathLike[str], complete: bool = False) -> RecordingContents:
    """Load the first recording store of the ``.rrd`` at ``path``. ``complete``: refuse a file
    without Rerun's footer (a writer stopped before it closed the file: the last chunks are
    missing), `DataError`."""
    reader = _open(path, complete)
    stores = reader.recordings()
    if not stores:
        raise UsageError(f"{os.fspath(path)!r} holds no recording (only blueprints?)")
    out = RecordingContents(application_id=stores[0].application_id)
    for chunk in reader.stream(store=stores[0]):
        entity = chunk.entity_path
        if entity.startswith("/__"):  # recording properties
            continue
        out.entities.add(entity)
        out.timelines.update(chunk.timeline_names)
        rb = chunk.to_record_batch()
        comps = {n for n in rb.schema.names if ":" in n}
        (out.static_components if chunk.is_static else out.temporal_components)[entity] |= comps
        out._batches[entity].append(rb)
    return out


def _open(path: str | os.PathLike[str], complete: bool = False) -> RrdReader:
    """An `RrdReader` on ``path``, or a `UsageError` saying what is wrong with the file (with
    ``complete``, a `DataError` for a file without its footer: truncated)."""
    import warnings

    if not os.path.isfile(path):
        raise UsageError(f"no recording at {os.fspath(path)!r}")
    try:
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            reader = RrdReader(os.fspath(path))
    except RuntimeError as exc:  # not an .rrd, truncated, or another Rerun version's encoding
        raise UsageError(f"{os.fspath(path)!r} is not a readable Rerun recording: "
                         f"{' '.join(str(exc).split())}") from None
    if complete and any("no footer" in str(w.message) for w in seen):
        raise DataError(f"{os.fspath(path)}: a truncated Rerun recording (no footer: its writer stopped before "
                        "closing it); record it again")
    return reader

"""Read a finished `.rrd` back with the Rerun SDK (`rerun.chunk.RrdReader`): which entities,
timelines and components it holds, and the body-pose series a `MujocoLogger` wrote.

Meant for tests and for commands that check a recording ("did this run log the robot?").
Times on ``sim_time`` come back in seconds; Rerun stores durations as int64 nanoseconds.
"""

from __future__ import annotations

import os
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray
from rerun.chunk import RrdReader

from twin.errors import UsageError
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


def read_recording(path: str | os.PathLike[str]) -> RecordingContents:
    """Load the first recording store of the ``.rrd`` at ``path``."""
    if not os.path.isfile(path):
        raise UsageError(f"no recording at {os.fspath(path)!r}")
    reader = RrdReader(os.fspath(path))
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

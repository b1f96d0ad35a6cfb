"""`EpisodeCapture`: one episode of `twin.rl.episode.run_episode` kept for a dataset.

Hooked into the loop (``on_start`` / ``before_step`` / ``on_step``), it keeps

* the robot's frames at a fixed rate of robot time from a `FrameSource`: on a twin
  `TwinFrames` (`twin.dataset.frames.FrameSampler`, a controller of the twin's scene — the
  in-process twin, or the offset cell in the same process); on an emulated or real cell the
  robot side's readings (`hardware.episode.dataset_capture.CellFrames`: RTDE, Modbus, the
  camera's images);
* per removal (`Removal`): the frame at which the policy chose, the chosen slot and object, the
  target's slot, the observation's boxes in every feature set of `twin.rl.features.FEATURE_SETS`
  ((n_max, F+1) each, the mask last), the outcome (success, failure reason, O_d = objects moved
  by more than 1 cm, D_total m, objects moved beyond 5 cm), the critic's scores (Q, the
  influence or exposure, S; NaN where the policy has none) and the cell's kind (``source``:
  ``twin``, ``emulated``, ``real``);
* for a twin (the scene at hand) the replay sidecar: the compiled MuJoCo model (MJB bytes) and,
  before every removal, the full physics state (``mjSTATE_INTEGRATION``), the removed objects and
  the controllers' state (`twin.skill.rig.Rig.snapshot`), so a removal can be replayed exactly
  (`twin.dataset.replay`).

Nothing here reads the world's truth on the robot side: the boxes kept are the observation's
(perceived ones in perception mode), and the sidecar's physics state is the simulator's own
record for replay, not an input of any policy.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import mujoco
import numpy as np

from twin.dataset.frames import Frames, FrameSampler
from twin.errors import UsageError
from twin.rl.features import FEATURE_SETS, state_from_boxes
from twin.sim import physics

CELL_KINDS = ("twin", "emulated", "real")


@dataclass
class Removal:
    """One removal of an episode (see the module docstring)."""

    step: int
    frame: int
    slot: int
    object: str
    target_slot: int
    success: bool
    reason: str
    moved: int  # O_d
    disturbance_m: float  # D_total
    moved_far: int
    source: str
    scores: dict[str, np.ndarray]  # q, influence, score: (n_max,) float32, NaN where none
    features: dict[str, np.ndarray]  # feature set -> (n_max, F+1) float32


@dataclass
class Sidecar:
    """The twin's replay record: ``model`` MJB bytes; per removal ``states`` (R, S) float64,
    ``removed`` (names), ``rig`` (the controllers' state, JSON-able)."""

    model: bytes
    states: list[np.ndarray] = field(default_factory=list)
    removed: list[list[str]] = field(default_factory=list)
    rig: list[dict[str, Any]] = field(default_factory=list)


@dataclass
class Episode:
    """A captured episode: ``meta`` (scenario, seed, objects, target, policy, mode, source,
    observation source, fps, the episode record), its frames, removals and sidecar."""

    meta: dict[str, Any]
    frames: Frames
    removals: list[Removal]
    sidecar: Sidecar | None


def encode_rig(state: dict[str, Any]) -> dict[str, Any]:
    """`Rig.snapshot` as JSON-able values (arrays, enums and commands tagged)."""
    from twin.robot.interface import GripperCommand, GripperMode

    def enc(v: Any) -> Any:
        if isinstance(v, GripperMode):
            return ["mode", int(v)]
        if isinstance(v, GripperCommand):
            return ["command", int(v.position), int(v.speed), int(v.force)]
        if isinstance(v, np.ndarray):
            return ["array", v.tolist(), str(v.dtype)]
        if isinstance(v, tuple):
            return ["tuple", list(v)]
        return ["value", v.item() if isinstance(v, np.generic) else v]

    return {"q_cmd": enc(np.asarray(state["q_cmd"])), "gripper": {k: enc(v) for k, v in state["gripper"].items()}}


def decode_rig(state: dict[str, Any]) -> dict[str, Any]:
    """Inverse of `encode_rig`."""
    from twin.robot.interface import GripperCommand, GripperMode

    def dec(v: list[Any]) -> Any:
        kind = v[0]
        if kind == "mode":
            return GripperMode(v[1])
        if kind == "command":
            return GripperCommand(*v[1:])
        if kind == "array":
            return np.array(v[1], dtype=v[2])
        return tuple(v[1]) if kind == "tuple" else v[1]

    return {"q_cmd": dec(state["q_cmd"]), "gripper": {k: dec(v) for k, v in state["gripper"].items()}}


def model_bytes(model: mujoco.MjModel) -> bytes:
    """The compiled model as MJB bytes (`mujoco.MjModel.from_binary_path` reads them back)."""
    buf = np.zeros(mujoco.mj_sizeModel(model), np.uint8)
    mujoco.mj_saveModel(model, None, buf)
    return buf.tobytes()


def _scores(decision: dict[str, Any], n_max: int) -> dict[str, np.ndarray]:
    out = {}
    for key in ("q", "influence", "score"):
        vals = decision.get(key) or []
        arr = np.full(n_max, np.nan, np.float32)
        arr[: len(vals)] = [np.nan if v is None else float(v) for v in vals[:n_max]]
        out[key] = arr
    return out


class FrameSource(Protocol):
    """Where an episode's frames come from: ``start(env)`` (returns extra episode metadata)
    once the episode is reset, ``count()`` frames kept so far, ``stop(env)`` the frames."""

    def start(self, env: Any) -> dict[str, Any]: ...

    def count(self) -> int: ...

    def stop(self, env: Any) -> Frames: ...


class TwinFrames:
    """`FrameSource` of a twin: a `FrameSampler` on the env's scene (``env.rig``), the first
    frame the cell as the episode starts."""

    def __init__(self, fps: float) -> None:
        self.fps = fps
        self.sampler: FrameSampler | None = None

    def start(self, env: Any) -> dict[str, Any]:
        scene = env.rig.scene
        meta: dict[str, Any] = {"objects": len(scene.object_names)}
        if getattr(env, "physics", None) is not None:
            meta["physics"] = env.physics.to_json()
        self.sampler = FrameSampler(scene, env.rig.arm, env.rig.gripper, self.fps)
        scene.controllers.append(self.sampler)
        self.sampler.sample(scene.time)  # the first frame: the cell as the episode starts
        self.sampler._next_t = scene.time + 1.0 / self.fps
        return meta

    def count(self) -> int:
        return 0 if self.sampler is None else self.sampler.count()

    def stop(self, env: Any) -> Frames:
        assert self.sampler is not None
        scene = env.rig.scene
        if self.sampler in scene.controllers:
            scene.controllers.remove(self.sampler)
        frames = self.sampler.frames()
        self.sampler.close()
        return frames


class EpisodeCapture:
    """Hooks for `run_episode` (pass ``capture.on_start`` etc., or chain them with yours).

    Args:
        source: the cell's kind, one of `CELL_KINDS`.
        fps: frames per second of robot time.
        sidecar: keep the twin's replay sidecar (needs the env's scene and rig: a twin).
        meta: extra fields for the episode's metadata (policy, objects, ...).
        frame_source: where the frames come from (`FrameSource`); None: the twin's own scene
            (`TwinFrames`, the env must be a twin). A cell's comes from the robot side
            (`hardware.episode.dataset_capture.CellFrames`).
    """

    def __init__(self, source: str, fps: float = 2.0, sidecar: bool = True, meta: dict[str, Any] | None = None,
                 frame_source: FrameSource | None = None) -> None:
        if source not in CELL_KINDS:
            raise UsageError(f"unknown cell kind {source!r}; allowed: {', '.join(CELL_KINDS)}")
        self.source, self.fps, self.want_sidecar, self.meta = source, fps, sidecar, dict(meta or {})
        self.frame_source: FrameSource | None = frame_source
        self.sidecar: Sidecar | None = None
        self.removals: list[Removal] = []
        self._pending: dict[str, Any] = {}

    def on_start(self, env: Any) -> None:
        if env.mode != "physical":
            raise UsageError("a dataset records the robot's frames: physical removals only "
                             f"(this episode: mode {env.mode})")
        if self.frame_source is None:
            if getattr(env, "rig", None) is None:
                raise UsageError("a dataset of a cell needs the cell's frame source (`clutternav run --dataset`); "
                                 "this episode has no twin to sample")
            self.frame_source = TwinFrames(self.fps)
        self.meta.update(self.frame_source.start(env))
        if self.want_sidecar:
            if getattr(env, "rig", None) is None:
                raise UsageError("the replay sidecar is the twin's physics state: a cell has none (sidecar=False)")
            self.sidecar = Sidecar(model_bytes(env.rig.scene.model))

    def before_step(self, env: Any, slot: int, decision: dict[str, Any]) -> None:
        assert self.frame_source is not None
        obs = env.last
        feats = {fs: state_from_boxes(obs.boxes, physics.TABLE_TOP_Z, fs) for fs in FEATURE_SETS}
        self._pending = {"frame": max(self.frame_source.count() - 1, 0), "feats": feats,
                         "scores": _scores(decision, env.n_max)}
        if self.sidecar is not None:
            scene_snap, rig_state = env.snapshot()
            self.sidecar.states.append(scene_snap.state.copy())
            self.sidecar.removed.append(sorted(scene_snap.removed))
            self.sidecar.rig.append(encode_rig(rig_state))

    def on_step(self, env: Any, rec: Any) -> None:
        o, p = rec.outcome, self._pending
        self.removals.append(Removal(
            step=len(self.removals), frame=p["frame"], slot=int(rec.slot), object=str(rec.object),
            target_slot=-1 if rec.target_slot is None else int(rec.target_slot), success=bool(o["success"]),
            reason=str(o["outcome"]), moved=int(o["moved"]), disturbance_m=float(o["disturbance_m"]),
            moved_far=int(o.get("moved_far", 0)), source=self.source, scores=p["scores"], features=p["feats"]))

    def finish(self, env: Any, result: Any) -> Episode:
        """The captured episode (the frame source stopped: a twin's sampler taken off its scene)."""
        return self._episode(env, result.scenario, result.scenario_seed, result.target, result.policy, result.mode,
                             result.source, result.to_json())

    def finish_faulted(self, env: Any, fault: str, scenario: str, scenario_seed: int, policy: str) -> Episode:
        """The episode up to a fault that stopped it (a protective stop, a gripper fault): its
        frames and removals so far; the record says ``end: fault`` and what the fault was."""
        record = {"success": False, "end": "fault", "fault": fault, "attempts": len(self.removals),
                  "removals": sum(r.success for r in self.removals),
                  "disturbance_m": sum(r.disturbance_m for r in self.removals)}
        return self._episode(env, scenario, scenario_seed, str(getattr(env, "target", "")), policy, env.mode,
                             env.source, record)

    def _episode(self, env: Any, scenario: str, seed: int, target: str, policy: str, mode: str, observation: str,
                 record: dict[str, Any]) -> Episode:
        assert self.frame_source is not None
        frames = self.frame_source.stop(env)
        meta = {"scenario": scenario, "scenario_seed": int(seed), "target": target, "policy": policy, "mode": mode,
                "observation": observation, "source": self.source, "fps": float(self.fps), "record": record,
                **self.meta}
        return Episode(meta, frames, list(self.removals), self.sidecar)

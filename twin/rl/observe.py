"""What the critic sees: per-slot boxes from ground truth or from the depth camera.

``source="truth"`` (the paper's setting): slot i is the scene's i-th object for the whole
episode; removed objects are empty slots.

``source="perception"``: the overhead camera is rendered (depth and colour),
`twin.perception.perceive` returns the visible objects' boxes, slots are the detections in the
pipeline's order (re-assigned at every observation: detections carry no identity). Only what the
camera sees exists. The target slot is the detection whose pixels have the target's colour
(`twin.perception.target`, default black); when none does (the target is hidden) there is no
target slot. The observation carries the segmented cloud (the non-table points above the table,
base frame) in ``extras["cloud"]``, which grasp planning uses as obstacles.
Ground truth in perception mode, for scoring only: each detection is linked to the nearest
present true object (within ``match_gate``) in ``names`` — that tells the twin which body a
removal took (success, disturbance) and feeds the metrics; the robot side never reads it.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from twin import truth
from twin.errors import UsageError
from twin.geometry.box import Box
from twin.perception.target import TargetColour
from twin.rl.features import N_MAX, build_state, observation
from twin.sim import physics
from twin.sim.scene import Scene

SOURCES = ("truth", "perception")
CLOUD_ABOVE_TABLE = 0.005  # m; cloud points lower than this are table
OWN_MARGIN = 0.02  # m around an object's estimated box whose points count as the object's own


def obstacle_points(cloud: np.ndarray, box: Box, margin: float = OWN_MARGIN) -> np.ndarray:
    """The cloud's points that are not the object's own: outside its box grown by ``margin``
    (perceived boxes are partial, so its own points may stick out a little)."""
    from twin.geometry.transforms import quat_to_matrix

    if len(cloud) == 0:
        return cloud
    local = (cloud - np.asarray(box.pos)) @ quat_to_matrix(box.quat)
    inside = np.all(np.abs(local) <= 0.5 * np.asarray(box.size) + margin, axis=1)
    return cloud[~inside]


@dataclass
class Observation:
    obs: np.ndarray  # (n_max, F+1) float32, last column the mask
    boxes: list[Box | None]  # per slot, base frame
    names: list[str | None]  # per slot: the true object behind it (None: none / unmatched)
    target_slot: int | None
    extras: dict[str, object] = field(default_factory=dict)

    @property
    def valid(self) -> np.ndarray:
        return self.obs[:, -1] > 0.5

    def slot_of(self, name: str) -> int | None:
        return self.names.index(name) if name in self.names else None


def truth_observation(names: Sequence[str], boxes: Mapping[str, Box], removed: Collection[str],
                      target: str | None, n_max: int = N_MAX, feature_set: str = "paper") -> Observation:
    """The paper's setting: slot i is object ``names[i]`` for the whole episode, its true box;
    removed objects are empty slots. ``target`` names the target (its slot, when present)."""
    slot_names: list[str | None] = [n if n not in removed and n in boxes else None for n in names]
    slot_boxes: list[Box | None] = [boxes[n] if n else None for n in slot_names]
    slots = [i for i, n in enumerate(slot_names) if n is not None]
    feats, mask = build_state([slot_boxes[i] for i in slots], physics.TABLE_TOP_Z, slots, n_max,  # type: ignore[misc]
                              feature_set)
    slot_names += [None] * (n_max - len(slot_names))
    slot_boxes += [None] * (n_max - len(slot_boxes))
    t = slot_names.index(target) if target in slot_names else None
    return Observation(observation(feats, mask), slot_boxes, slot_names, t)


def perceived_observation(dets: Sequence[Box], names: Sequence[str | None], target_slot: int | None,
                          points: np.ndarray, n_max: int = N_MAX, feature_set: str = "paper",
                          extras: Mapping[str, object] | None = None) -> Observation:
    """Slots are the detections ``dets`` in order (at most ``n_max``); ``names[k]`` is what the
    caller knows of detection k (the scoring link, a tracked identity, or None); ``points``: the
    pipeline's deprojected points (..., 3), base frame — those above the table become
    ``extras["cloud"]``, the obstacles grasp planning avoids."""
    dets = list(dets)[:n_max]
    feats, mask = build_state(dets, physics.TABLE_TOP_Z, None, n_max, feature_set)
    boxes: list[Box | None] = [*dets, *[None] * (n_max - len(dets))]
    slot_names = list(names)[: len(dets)] + [None] * (n_max - min(len(names), len(dets)))
    pts = np.asarray(points).reshape(-1, 3)
    cloud = pts[np.isfinite(pts).all(axis=1) & (pts[:, 2] > physics.TABLE_TOP_Z + CLOUD_ABOVE_TABLE)]
    t = target_slot if target_slot is not None and target_slot < len(dets) else None
    return Observation(observation(feats, mask), boxes, slot_names, t, {"cloud": cloud, **(extras or {})})


def link_to_truth(dets: Sequence[Box], present: Sequence[str], positions: np.ndarray,
                  gate: float) -> list[str | None]:
    """The true object behind each detection: the nearest of ``present`` (their ``positions``,
    (P, 3) m) within ``gate`` m, each at most once. Ground truth: for scoring only."""
    P = np.asarray(positions, dtype=float).reshape(-1, 3)
    names: list[str | None] = []
    taken: set[str] = set()
    for d in dets:
        dist = np.linalg.norm(P - d.pos, axis=1) if len(present) else np.array([])
        k = int(np.argmin(dist)) if dist.size else -1
        ok = k >= 0 and dist[k] < gate and present[k] not in taken
        names.append(present[k] if ok else None)
        if ok:
            taken.add(present[k])
    return names


class Observer:
    """Builds `Observation`s of a scene. The renderer is created on first use (perception)."""

    def __init__(
        self,
        scene: Scene,
        source: str = "truth",
        n_max: int = N_MAX,
        noise: bool = False,
        seed: int = 0,
        match_gate: float = 0.05,
        stride: int = 2,
        feature_set: str = "paper",
        target_colour: TargetColour | None = None,
    ) -> None:
        if source not in SOURCES:
            raise UsageError(f"unknown observation source {source!r}; allowed: {', '.join(SOURCES)}")
        if len(scene.object_names) > n_max:
            raise UsageError(f"the scene has {len(scene.object_names)} objects, more than N_max = {n_max}")
        self.scene, self.source, self.n_max = scene, source, n_max
        self.noise, self.match_gate, self.stride = noise, match_gate, stride
        self.feature_set = feature_set
        self.target_colour = target_colour if target_colour is not None else TargetColour()
        self.rng = np.random.default_rng(seed)
        self._renderer = None
        self.last_perception: object | None = None
        self.last_frame: object | None = None

    def observe(self, target: str | None) -> Observation:
        if self.source == "truth":
            return self._truth(target)
        return self._perceive(target)

    def _truth(self, target: str | None) -> Observation:
        sc = self.scene
        boxes = {b.name: b for b in sc.true_boxes(sc.present)}
        return truth_observation(sc.object_names, boxes, sc.removed, target, self.n_max, self.feature_set)

    def _perceive(self, target: str | None) -> Observation:
        """Boxes, target and cloud from the camera only; ``target`` (the true name) is unused."""
        import mujoco

        from twin.perception import PerceptionParams, perceive
        from twin.perception.camera import CameraModel, DepthNoise, render
        from twin.perception.target import find_target

        sc = self.scene
        cam = CameraModel.from_mujoco(sc.model, sc.data, "overhead")
        if self._renderer is None:
            self._renderer = mujoco.Renderer(sc.model, cam.height, cam.width)
        frame = render(self._renderer, sc.data, cam, rgb=True,
                       noise=DepthNoise() if self.noise else None, rng=self.rng)
        params = PerceptionParams.for_noisy_depth() if self.noise else PerceptionParams(stride=self.stride)
        exclude = None
        if sc.with_robot:  # the robot's own links are not objects (robot-side data: joint angles)
            from twin.perception.self_filter import inside_any, robot_volumes

            vols = robot_volumes(sc.model, sc.data, sc.arm_prefix)
            exclude = lambda pts: inside_any(pts, vols)  # noqa: E731
        result = perceive(frame.depth, cam, params, exclude=exclude)
        self.last_perception, self.last_frame = result, frame
        dets = list(result.boxes)[: self.n_max]
        assert frame.rgb is not None
        k, score = find_target(frame.rgb, result, self.target_colour)
        present = sc.present
        with truth.scoring():  # the link is for scoring only: the robot side never reads it
            names = link_to_truth(dets, present, sc.positions(present), self.match_gate)
        return perceived_observation(dets, names, k, result.points, self.n_max, self.feature_set,
                                     {"target_score": score})

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

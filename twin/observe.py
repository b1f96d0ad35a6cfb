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

from dataclasses import dataclass, field

import numpy as np

from twin import physics
from twin.errors import UsageError
from twin.features import N_MAX, build_state, observation
from twin.interface import Box
from twin.perception.target import TargetColour
from twin.scene import Scene

SOURCES = ("truth", "perception")
CLOUD_ABOVE_TABLE = 0.005  # m; cloud points lower than this are table
OWN_MARGIN = 0.02  # m around an object's estimated box whose points count as the object's own


def obstacle_points(cloud: np.ndarray, box: Box, margin: float = OWN_MARGIN) -> np.ndarray:
    """The cloud's points that are not the object's own: outside its box grown by ``margin``
    (perceived boxes are partial, so its own points may stick out a little)."""
    from twin.transforms import quat_to_matrix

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
        names: list[str | None] = [n if n not in sc.removed else None for n in sc.object_names]
        boxes: list[Box | None] = [sc.true_boxes([n])[0] if n else None for n in names]
        slots = [i for i, n in enumerate(names) if n is not None]
        feats, mask = build_state([boxes[i] for i in slots], physics.TABLE_TOP_Z, slots, self.n_max,  # type: ignore[misc]
                                  self.feature_set)
        names += [None] * (self.n_max - len(names))
        boxes += [None] * (self.n_max - len(boxes))
        t = names.index(target) if target in names else None
        return Observation(observation(feats, mask), boxes, names, t)

    def _perceive(self, target: str | None) -> Observation:
        """Boxes, target and cloud from the camera only; ``target`` (the true name) is unused."""
        import mujoco

        from twin.camera import CameraModel, DepthNoise, render
        from twin.perception import PerceptionParams, perceive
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
            from twin.self_filter import inside_any, robot_volumes

            vols = robot_volumes(sc.model, sc.data, sc.arm_prefix)
            exclude = lambda pts: inside_any(pts, vols)  # noqa: E731
        result = perceive(frame.depth, cam, params, exclude=exclude)
        self.last_perception, self.last_frame = result, frame
        dets = list(result.boxes)[: self.n_max]
        assert frame.rgb is not None
        k, score = find_target(frame.rgb, result, self.target_colour)
        t = k if k is not None and k < len(dets) else None
        names = self._link_truth(dets)  # scoring only
        feats, mask = build_state(dets, physics.TABLE_TOP_Z, None, self.n_max, self.feature_set)
        boxes: list[Box | None] = list(dets) + [None] * (self.n_max - len(dets))
        names += [None] * (self.n_max - len(names))
        pts = result.points.reshape(-1, 3)
        cloud = pts[np.isfinite(pts).all(axis=1) & (pts[:, 2] > physics.TABLE_TOP_Z + CLOUD_ABOVE_TABLE)]
        return Observation(observation(feats, mask), boxes, names, t,
                           {"cloud": cloud, "target_score": score})

    def _link_truth(self, dets: list[Box]) -> list[str | None]:
        """The true object behind each detection (nearest present within ``match_gate``, each
        at most once). Ground truth: for the twin's scoring and bookkeeping only."""
        sc = self.scene
        present = sc.present
        P = sc.positions(present)
        names: list[str | None] = []
        taken: set[str] = set()
        for d in dets:
            dist = np.linalg.norm(P - d.pos, axis=1) if len(present) else np.array([])
            k = int(np.argmin(dist)) if dist.size else -1
            ok = k >= 0 and dist[k] < self.match_gate and present[k] not in taken
            names.append(present[k] if ok else None)
            if ok:
                taken.add(present[k])
        return names

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

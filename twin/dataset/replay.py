"""Replay a twin episode from its sidecar and compare it with what was recorded.

The sidecar (`twin.dataset.capture.Sidecar`) holds the compiled model (MJB) and, before every
removal, the full physics state, the removed objects and the controllers' state. MuJoCo's state
vector does not hold which bodies are asleep, and `twin.sim.scene.Scene.restore` wakes them all
(restoring the state before a removal and playing it gave another, sub-millimetre D_total on
hw_surface seed 1), so a removal played from a restored state is not exact. The replay
therefore plays the *whole* episode again from its start: it rebuilds the episode's scenario
(name, seed, object count, target, physics offsets — from the episode's meta), refuses if the
rebuilt model's bytes differ from the sidecar's (other code or assets: it could not be exact),
and then, removal by removal, checks that the physics state equals the recorded one bit for bit
and removes the recorded slot (the policy is not asked again: the choice is the record's).

`compare` lists the outcome fields in which a replayed removal differs (empty: reproduced).
Tested on truth-mode episodes; a perception episode renders and perceives in the same order with
the same seeds, so it should replay the same way on the same machine and MuJoCo build, but that
is not tested.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from twin.dataset.capture import Episode, model_bytes
from twin.errors import DataError

COMPARED = ("success", "outcome", "moved", "disturbance_m", "moved_far")


def replay_episode(episode: Episode) -> list[dict[str, Any]]:
    """Per removal of ``episode``: the replayed outcome record plus ``state_matches`` (the
    physics state before it equals the sidecar's)."""
    from twin.rl.env import RemovalEnv
    from twin.sim.offsets import PhysicsOffsets

    side = episode.sidecar
    if side is None:
        raise DataError(f"episode {episode.meta.get('episode_index')} has no replay sidecar (recorded on the "
                        f"{episode.meta.get('source')} cell through the robot's protocols, whose physics state is "
                        "not known; twin episodes, also of an offset cell, keep one)")
    m = episode.meta
    physics = PhysicsOffsets(**m["physics"]) if m.get("physics") else None
    env = RemovalEnv(mode="physical", source=m.get("observation", "truth"), physics=physics)
    out = []
    try:
        env.reset(seed=0, options={"scenario": m["scenario"], "scenario_seed": int(m["scenario_seed"]),
                                   "objects": m.get("objects"), "target": m.get("target") or None})
        assert env.scenario is not None
        if model_bytes(env.scenario.scene.model) != side.model:
            raise DataError("the rebuilt twin's model differs from the one in the sidecar (other code, assets or "
                            "physics offsets): the episode cannot be replayed exactly")
        for k, rec in enumerate(episode.removals):
            scene_snap, _ = env.snapshot()
            same = k < len(side.states) and np.array_equal(scene_snap.state, side.states[k])
            scores = np.full(env.n_max, -1.0, np.float32)
            scores[rec.slot] = 1.0
            _, _, _, _, info = env.step(scores)
            out.append({**info["outcome"], "state_matches": bool(same)})
    finally:
        env.close()
    return out


def compare(recorded: Any, replayed: dict[str, Any]) -> list[str]:
    """The fields of `COMPARED` in which ``replayed`` differs from the `Removal` ``recorded``
    (exactly: a replay is bit for bit or it is not one), and the state check."""
    want = {"success": recorded.success, "outcome": recorded.reason, "moved": recorded.moved,
            "disturbance_m": recorded.disturbance_m, "moved_far": recorded.moved_far}
    out = [f"{k}: recorded {want[k]}, replayed {replayed.get(k)}" for k in COMPARED if want[k] != replayed.get(k)]
    if not replayed.get("state_matches", True):
        out.append("the physics state before the removal differs from the sidecar's")
    return out

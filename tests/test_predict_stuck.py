"""Predict before acting (the executed candidate is the one predicted best; the twin is restored
exactly) and episodes that know when they are stuck (end early, never retry an unchanged
failure)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from twin.rl.env import RemovalEnv
from twin.rl.episode import run_episode
from twin.sim import physics
from twin.sim.compose import ObjectSpec
from twin.sim.scenarios import ALL_SCENARIOS, ScenarioInfo
from twin.skill.grasp_rank import rank_grasps
from twin.skill.predict import PredictParams, TwinPredictor
from twin.skill.rig import Rig
from twin.skill.skill import SkillParams

SIDE = 0.08


def _state(rig: Rig) -> np.ndarray:
    m, d = rig.scene.model, rig.scene.data
    out = np.empty(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_getState(m, d, out, mujoco.mjtState.mjSTATE_INTEGRATION)
    return out


def test_prediction_restores_the_twin_exactly(scenario_factory):
    rig = Rig.build("clutter", 4)
    name = rig.top_object()
    box = rig.scene.true_boxes([name])[0]
    others = rig.scene.true_boxes([n for n in rig.scene.present if n != name])
    feasible = [g for g in rank_grasps(box, others) if g.feasible]
    assert len(feasible) >= 2
    state, ctrl = _state(rig), rig.snapshot()
    removed, executed = set(rig.scene.removed), len(rig.arm.executed)
    rig.arm.ignore = {name}
    order, info = TwinPredictor(rig, name, box, others, SkillParams(), PredictParams(candidates=2))(feasible)
    assert len(info["tried"]) == 2 and all(t["success"] for t in info["tried"])
    np.testing.assert_array_equal(_state(rig), state)  # physics state: bit for bit
    assert rig.scene.removed == removed and len(rig.arm.executed) == executed
    np.testing.assert_array_equal(rig.arm.q_cmd, ctrl["q_cmd"])
    assert sorted(id(g) for g in order) == sorted(id(g) for g in feasible)  # a reordering, nothing lost


def test_with_prediction_the_executed_candidate_is_the_one_predicted_best():
    rig = Rig.build("clutter", 4)
    name = rig.top_object()
    out = rig.remove(name, "physical", predict=PredictParams(candidates=3))
    pred = out.prediction
    assert pred is not None and len(pred["tried"]) == 3
    ok = [t for t in pred["tried"] if t["success"]]
    best = min(ok, key=lambda t: (t["disturbance_m"], t["rank"]))
    assert pred["chosen_rank"] == best["rank"]
    executed = rig.last_skill.attempts[0]
    assert executed["pose"] == best["pose"]  # the very candidate predicted best was run first
    # the snapshot prediction of the executed candidate is the outcome (same state, same commands)
    assert pred["match"] and out.success
    assert pred["disturbance_error_m"] == pytest.approx(0.0, abs=1e-9)


def _grid(rng: np.random.Generator, n: int) -> tuple[list[ObjectSpec], list[int]]:
    """Nine touching boxes of one height: no pinch fits, no push can open room."""
    specs = []
    for k in range(9):
        i, j = divmod(k, 3)
        specs.append(ObjectSpec(f"box_{k:02d}", (SIDE, SIDE, SIDE), (0.5 + (i - 1) * (SIDE + 0.001),
                                (j - 1) * (SIDE + 0.001), physics.TABLE_TOP_Z + SIDE / 2 + 0.0005)))
    return specs, [4]


@pytest.fixture
def grid_scenario(monkeypatch):
    monkeypatch.setitem(ALL_SCENARIOS, "grid", ScenarioInfo(_grid, 9, (9, 9)))
    return "grid"


def _first_pick(obs, feasible, rng) -> int:
    return int(np.flatnonzero(feasible)[0])


def test_an_episode_with_nothing_graspable_ends_stuck_at_once(grid_scenario):
    env = RemovalEnv(mode="physical", scenarios=(grid_scenario,))
    res = run_episode(env, _first_pick, "first", grid_scenario, 0, max_steps=40)
    assert res.end == "stuck" and not res.success
    assert res.attempts == 0 and "grasped, pushed or tipped" in res.stuck_reason
    # the record names every remaining object and why it could not be taken
    assert sorted(res.stuck_objects) == sorted(env.scenario.scene.present)
    assert all("no pinch (" in why and "no push or tip" in why for why in res.stuck_objects.values())


def test_a_failed_object_is_not_retried_while_nothing_around_it_changed(grid_scenario):
    env = RemovalEnv(mode="physical", scenarios=(grid_scenario,))
    # offered every object (the paper's "any object" setting): each fails once, none twice
    res = run_episode(env, _first_pick, "first", grid_scenario, 0, max_steps=40, feasibility=False)
    tried = [s.object for s in res.steps]
    assert res.end == "stuck" and len(tried) == 9 and len(set(tried)) == 9
    assert all(not s.outcome["success"] for s in res.steps)
    assert res.attempts < 40  # ended long before the cap

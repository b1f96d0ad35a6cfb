"""The no-truth guarantee on every world, for whole episodes: in perception mode nothing the robot
side uses comes from ground truth (`twin.truth`).

`twin.rl.episode.run_episode` forbids the truth of every holder of it (`RemovalEnv.truth_holders`:
the world's scene, the emulated cell's world-state client, the arm's prediction twin) for the
whole episode: each truth accessor (`Scene.pos/quat/positions/true_boxes/in_bin`,
`TwinStateClient.boxes/pos`) raises `TruthLeak` outside a scoring block. Each test runs a
perception-mode episode to its end on one world — the in-process twin, the emulated cell (the
twin served as hardware, `clutternav run --camera twin --source perception`), and a camera cell
(`CameraWorld`: the emulated cell's depth camera and a calibration, no truth at all) — with
probes on the robot side that read the truth and must be refused, and checks that the truth was
forbidden throughout while the scoring still read it.
"""

from __future__ import annotations

import contextlib
import io
import json
from typing import Any

import numpy as np
import pytest
from loopback import free_port, fresh_host
from requires import require

from twin import truth
from twin.truth import TruthLeak

SCENARIO, SEED, OBJECTS = "stack", 0, 3  # a whole episode: every box taken out, the target the last


def _top(obs: Any, feasible: np.ndarray, rng: np.random.Generator) -> int:
    """The highest offered detection (a policy on the observation alone)."""
    return int(max(np.flatnonzero(feasible), key=lambda i: obs.boxes[i].pos[2]))


def _scene_is_refused(scene: Any) -> None:
    """Every object-truth accessor of ``scene`` raises on the robot side."""
    name = scene.object_names[0]
    for read in (lambda: scene.pos(name), lambda: scene.quat(name), lambda: scene.positions(),
                 lambda: scene.true_boxes(), lambda: scene.in_bin(name)):
        with pytest.raises(TruthLeak):
            read()


@pytest.fixture
def reads(monkeypatch: pytest.MonkeyPatch) -> list[tuple[str, bool]]:
    """Every truth read of the test: (accessor, whether the truth was forbidden then)."""
    seen: list[tuple[str, bool]] = []
    check = truth.check

    def spy(holder: Any, what: str) -> None:
        seen.append((what, bool(getattr(holder, "truth_forbidden", False))))
        check(holder, what)

    monkeypatch.setattr(truth, "check", spy)
    return seen


def test_in_process_twin_episode_never_reads_the_truth_on_the_robot_side(reads: list[tuple[str, bool]]) -> None:
    from twin.rl.env import RemovalEnv
    from twin.rl.episode import run_episode

    env = RemovalEnv(mode="physical", source="perception")
    probed: list[int] = []

    def policy(obs: Any, feasible: np.ndarray, rng: np.random.Generator) -> int:
        assert env.scenario is not None
        _scene_is_refused(env.scenario.scene)  # the policy, the skill, the planner: the robot side
        probed.append(1)
        return _top(obs, feasible, rng)

    try:
        res = run_episode(env, policy, "top", SCENARIO, SEED, OBJECTS, max_steps=10)
    finally:
        env.close()
    assert res.end in ("target", "empty") and res.removals == OBJECTS, res  # the whole episode
    assert len(probed) == res.attempts
    assert any(f for _, f in reads) and {w for w, f in reads if f} >= {"Scene.pos", "Scene.in_bin"}  # scoring read it
    assert env.scenario is not None and not env.scenario.scene.truth_forbidden  # lifted after the episode
    env2 = RemovalEnv(mode="physical", source="truth")  # truth mode: the robot may read the truth
    env2.reset(seed=0, options={"scenario": SCENARIO, "scenario_seed": SEED, "objects": OBJECTS})
    assert env2.scenario is not None and len(env2.scenario.scene.true_boxes()) == OBJECTS
    env2.close()


# --- the hardware worlds (ur_rtde and pymodbus against the twin served as hardware) -----------
require("rtde_control")
HOST = fresh_host()


@pytest.fixture
def cell(request: pytest.FixtureRequest) -> Any:
    """The emulated cell of ``request.param`` (scenario, seed, objects), default the stack."""
    from hardware.emulate.twin_server import TwinServerConfig, TwinServerProcess

    scenario, seed, n = getattr(request, "param", (SCENARIO, SEED, OBJECTS))
    cfg = TwinServerConfig(scenario, seed, n, host=HOST, modbus_port=free_port(HOST), state_port=free_port(HOST),
                           realtime_factor=3.0)
    with TwinServerProcess(cfg) as server:
        yield server, cfg


def _probe_prediction_twin(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Before every arm command: the prediction twin's object poses are refused to the robot side."""
    from hardware.episode.shadow import PredictedArm

    probed: list[int] = []
    move = PredictedArm._move

    def probing(self: Any, *a: Any, **k: Any) -> Any:
        _scene_is_refused(self.twin.scene)
        probed.append(1)
        return move(self, *a, **k)

    monkeypatch.setattr(PredictedArm, "_move", probing)
    return probed


def test_emulated_cell_episode_never_reads_the_truth_on_the_robot_side(cell: Any, reads: list[tuple[str, bool]],
                                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    from twin.cli import main

    server, cfg = cell
    probed = _probe_prediction_twin(monkeypatch)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["run", "--robot", HOST, "--gripper", HOST, "--gripper-port", str(cfg.modbus_port), "--state-port",
                     str(cfg.state_port), "--camera", "twin", "--source", "perception", "--policy", "geometric",
                     "--max-steps", "10", "--json"])
    assert code == 0, buf.getvalue()[-400:]
    res = json.loads(buf.getvalue())
    assert res["end"] in ("target", "empty") and res["removals"] == OBJECTS, res  # the whole episode
    assert probed  # the robot side was probed at every command
    forbidden = {w for w, f in reads if f}
    assert "TwinStateClient.boxes" in forbidden  # the truth was forbidden, and only scoring read it
    assert len(server.info()["binned"]) == OBJECTS  # what the emulated cell says happened


# three boxes apart on the table: a camera cannot tell a stack's revealed box from one that fell back
@pytest.mark.parametrize("cell", [("clutter", 0, OBJECTS)], indirect=True)
def test_camera_cell_episode_has_no_truth_and_plans_around_what_it_sees(cell: Any, reads: list[tuple[str, bool]],
                                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    from hardware.drivers.planner import TwinPlanner
    from hardware.drivers.robotiq3f import Robotiq3F, Robotiq3FConfig
    from hardware.drivers.ur_arm import URArm, URArmConfig
    from hardware.emulate.twin_state import TwinStateClient
    from hardware.episode.bin_check import BinRegion
    from hardware.episode.cell_env import CellEnv
    from hardware.episode.shadow import PredictedArm, PredictedGripper, Tracking
    from hardware.episode.world import CameraWorld
    from twin.geometry.transforms import pose_to_T
    from twin.rl.episode import run_episode
    from twin.skill.rig import Rig

    server, cfg = cell
    probed = _probe_prediction_twin(monkeypatch)
    twin = Rig.build("stack", 0, 1)  # the prediction twin of a real cell: the robot alone (its one box deleted)
    twin.scene.delete(twin.scene.object_names[0])
    tcp = (0.0, 0.0, 0.2185, 0.0, 0.0, 0.0)
    tracking = Tracking(pose_to_T(np.array(tcp)))
    camera = TwinStateClient(HOST, cfg.state_port)  # only its depth frames: the cell's camera
    _, cam = camera.depth()
    planner = TwinPlanner.for_cell(twin.arm.ik.home_q)  # as `clutternav run` builds it
    with URArm(URArmConfig(host=HOST, tcp_offset=tcp, position_tol=0.005, joint_tol=0.01), planner=planner) as ur, \
            Robotiq3F(Robotiq3FConfig(HOST, cfg.modbus_port)) as grip:
        grip.activate()
        grip.set_mode("pinch")
        arm, gripper = PredictedArm(ur, twin, tracking, time_scale=3.0), PredictedGripper(grip, twin, tracking)
        world = CameraWorld(robot_q=ur.actual_q, depth=camera.depth, calibration=cam.T_base_cam,
                            bin=BinRegion.from_model(twin.scene.model), settle_wait_s=0.5)
        env = CellEnv(world, arm, gripper)
        planned: list[Any] = []
        plan_l = planner.plan_l

        def spy(*a: Any, **k: Any) -> Any:
            planned.append(planner.obstacle_boxes)
            return plan_l(*a, **k)

        planner.plan_l = spy  # type: ignore[method-assign]
        try:
            res = run_episode(env, _top, "top", world.scenario_name, world.scenario_seed, max_steps=10)
        finally:
            camera.close()
    assert world.truth() is None and world.truth_holders == ()
    why = [(s.outcome["outcome"], s.outcome["message"]) for s in res.steps]
    assert res.end == "empty" and res.removals == OBJECTS, why  # every box, confirmed by the camera alone
    assert all(s.object.startswith("obj_") for s in res.steps)  # tracked identities, never the twin's names
    assert probed and planned and all(p is not None for p in planned)  # the arm planned around what it saw
    assert not any(w.startswith("TwinStateClient") for w, _ in reads)  # no truth read at all
    assert len(server.info()["binned"]) == OBJECTS

"""One IK (`hardware.drivers.planner.TwinPlanner`): a dry run and an emulated run of the same episode
plan the same motions with the twin's planner — the URArm plans every line with the mink IK of
`SimArm` on the twin's model before sending it, and the emulated controller's own
``getInverseKinematics`` (DH) only cross-checks the planned end joints.

The emulated cell (twin over RTDE/dashboard/script/Modbus) is served on a random free loopback address."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest
from loopback import free_port, fresh_host
from requires import require

from hardware.drivers.planner import TwinPlanner
from hardware.emulate.twin_server import TwinServerConfig, TwinServerProcess
from twin.cli import main
from twin.geometry.transforms import T_to_pose
from twin.robot.interface import MotionResult
from twin.skill.rig import Rig

require("rtde_control")

HOST = fresh_host()
SCENARIO, SEED = "pyramid", 0
FIRST = 4  # motions compared: the approach and descent of the first pick, before the gripper closes


def _run(*args: str) -> dict:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["run", "--robot", HOST, "--gripper", HOST, "--camera", "twin", "--policy", "geometric",
                     "--max-steps", "1", "--json", *args])
    assert code == 0, buf.getvalue()[-500:]
    return json.loads(buf.getvalue())


def test_planner_is_the_sim_arms_planner() -> None:
    """Same model, same start, same goal: the URArm's planner ends where SimArm's plan_line ends."""
    rig = Rig.build("stack", 0, 3)
    planner = TwinPlanner.from_rig(rig)
    q0 = rig.arm.actual_q()
    T_flange_tcp = planner.T_flange_site  # the twin's own TCP
    goal = rig.arm.T_base_tcp().copy()
    goal[:3, 3] += [0.05, -0.03, -0.04]
    ours = planner.plan_l(q0, T_to_pose(goal), 0.25, 1.2, T_flange_tcp)
    theirs = rig.arm.plan_line(goal, 0.25, 1.2)
    assert not isinstance(ours, MotionResult) and not isinstance(theirs, MotionResult)
    np.testing.assert_allclose(ours.q, theirs.q, atol=1e-9)


@pytest.mark.slow
def test_dry_run_and_emulated_run_plan_the_same_first_motions() -> None:
    modbus, state = free_port(HOST), free_port(HOST)
    dry = _run("--dry-run", "--scenario", SCENARIO, "--seed", str(SEED))
    assert dry["steps"][0]["outcome"]["outcome"] == "success"  # was "unreachable" with the old DH IK
    cfg = TwinServerConfig(SCENARIO, SEED, host=HOST, modbus_port=modbus, state_port=state, realtime_factor=2.5)
    with TwinServerProcess(cfg):
        real = _run("--gripper-port", str(modbus), "--state-port", str(state))
    assert real["steps"][0]["object"] == dry["steps"][0]["object"]
    a, b = dry["planned"][:FIRST], real["planned"][:FIRST]
    assert len(a) == len(b) == FIRST
    for m, n in zip(a, b, strict=True):
        assert m["kind"] == n["kind"]
        np.testing.assert_allclose(m["target"], n["target"], atol=1e-3)  # m, rad: the same commands
        np.testing.assert_allclose(m["q_end"], n["q_end"], atol=2e-3)  # rad: the same plan
    lines = [m for m in real["planned"] if m["controller_ik_diff_rad"] is not None]
    assert lines and real["controller_ik_max_diff_rad"] < 0.05  # the controller's DH IK agrees

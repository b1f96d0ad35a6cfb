"""How a guarded move ended (`twin.robot.interface.Guarded`), the same on the twin and on the real
driver: each outcome is produced on the twin's `SimArm` (`twin.robot.guarded`) and on `URArm` over
ur_rtde against the emulated cell (the twin served as hardware), in the same situations, and the
two must agree — then what the skill does with each (`twin.skill.pick.try_pick`).

The situations, one box of the stack scenario (seed 0) on the table, the pinch closed:

* ``arrived``: a descent in free air to its goal;
* ``contact``: a descent onto the box's top, 3 cm into it, stopped at 15 N;
* ``held_up``: the same descent with a threshold the arm cannot push (5 kN): the fingers stall on
  the box (the twin's servos stop 3 cm short; the emulated controller raises a protective stop,
  as a real one does on a collision);
* ``backoff_failed``: the same descent at 15 N, but once the fingers touch, the planner's
  obstacle set gains a box around the gripper (something it knows of lies where the arm is), so
  the move back to the first contact is refused; on `URArm` also a protective stop as the back-off
  starts (the emulator's ``at_motion`` fault).
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np
import pytest
from loopback import free_port, fresh_host
from requires import require

from twin.geometry.box import Box
from twin.robot.contact import external_force, resisting
from twin.robot.interface import Guarded, MotionFailure, MotionResult
from twin.sim.physics import TABLE_TOP_Z
from twin.skill.rig import Rig

SPOT = (0.55, 0.25)  # an empty spot of the table
STALL_N = 5000.0  # a threshold no arm reaches: the descent stalls first
TOUCH_N = 2.0  # the resisting force (N) that tells the watchers the fingers touch


def _behind(tcp: np.ndarray) -> Box:
    """A box around the gripper (12 cm cube centred 12 cm above the TCP): the arm is inside it."""
    return Box("fallen_behind", np.array([tcp[0], tcp[1], tcp[2] + 0.12]), np.full(3, 0.12), np.array([1.0, 0, 0, 0]))


def _poses(box_pos: np.ndarray, box_top: float, tcp_z: float) -> dict[str, np.ndarray]:
    above = np.array([box_pos[0], box_pos[1], box_top + 0.10, np.pi, 0.0, 0.0])
    into = above.copy()
    into[2] = box_top - 0.03  # 3 cm into the box: only a contact (or a stall) ends the descent early
    high = np.array([SPOT[0], SPOT[1], tcp_z, np.pi, 0.0, 0.0])
    free = high.copy()
    free[2] = TABLE_TOP_Z + 0.20
    return {"above": above, "into": into, "high": high, "free": free}


def _twin_outcomes() -> dict[str, MotionResult]:
    rig = Rig.build("stack", 0, 1)
    name = rig.scene.object_names[0]
    pos = rig.scene.pos(name)
    top = pos[2] + rig.scene.specs[name].size[2] / 2
    rig.gripper.move(255, 255, 100)
    arm, sc = rig.arm, rig.scene
    p = _poses(pos, top, float(arm.actual_tcp_pose()[2]))
    out: dict[str, MotionResult] = {}
    assert arm.move_l(p["high"]).ok
    out["arrived"] = arm.move_until_contact(p["free"], 0.1, 1.0, 15.0)
    assert arm.move_l(p["high"]).ok and arm.move_l(p["above"]).ok
    snap, ctrl = sc.snapshot(), rig.snapshot()
    out["contact"] = arm.move_until_contact(p["into"], 0.05, 1.0, 15.0)
    sc.restore(snap)
    rig.restore(ctrl)
    out["held_up"] = arm.move_until_contact(p["into"], 0.05, 1.0, STALL_N)
    sc.restore(snap)
    rig.restore(ctrl)

    def watch(t: float) -> None:  # once the fingers touch, something is known to lie around the gripper
        f = resisting(external_force(sc.model, sc.data, arm.tool), np.array([0.0, 0.0, -1.0]))
        if f > TOUCH_N and arm.obstacle_boxes is None:
            arm.obstacle_boxes = [_behind(arm.actual_tcp_pose())]

    sc.controllers.append(watch)
    out["backoff_failed"] = arm.move_until_contact(p["into"], 0.05, 1.0, 15.0)
    sc.controllers.remove(watch)
    return out


def test_the_twin_produces_each_outcome_of_a_guarded_move() -> None:
    out = _twin_outcomes()
    assert {k: r.guarded for k, r in out.items()} == {k: Guarded(k) for k in out}
    assert out["arrived"].ok and not out["arrived"].contact
    assert out["contact"].ok and out["contact"].contact
    assert not out["held_up"].ok and out["held_up"].failure == MotionFailure.COLLISION and not out["held_up"].contact
    assert not out["backoff_failed"].ok and out["backoff_failed"].contact


# --- the same situations through ur_rtde against the emulated cell ---------------------------
require("rtde_control")
HOST = fresh_host()


@pytest.fixture(scope="module")
def cell() -> Any:
    from hardware.drivers.robotiq3f import Robotiq3F, Robotiq3FConfig
    from hardware.drivers.ur_arm import URArm, URArmConfig
    from hardware.emulate.twin_server import TwinServerConfig, TwinServerProcess
    from hardware.emulate.twin_state import TwinStateClient

    cfg = TwinServerConfig("stack", 0, objects=1, host=HOST, modbus_port=free_port(HOST),
                           state_port=free_port(HOST), realtime_factor=2.5)
    with TwinServerProcess(cfg) as server, TwinStateClient(HOST, cfg.state_port) as state, \
            Robotiq3F(Robotiq3FConfig(HOST, cfg.modbus_port)) as grip, \
            URArm(URArmConfig(host=HOST, tcp_offset=(0, 0, 0.2185, 0, 0, 0), position_tol=0.003)) as arm:
        grip.activate()
        grip.move(255, 255, 100, wait=True)
        (box,), _, _ = state.boxes()
        yield server, arm, box


def _recover(server: Any, arm: Any) -> None:
    server.call("unlock_protective_stop")
    assert arm.recover(timeout_s=5.0)


def _urarm_outcomes(server: Any, arm: Any, box: Box) -> dict[str, MotionResult]:
    top = float(box.pos[2] + box.size[2] / 2)
    p = _poses(box.pos, top, float(arm.actual_tcp_pose()[2]))
    out: dict[str, MotionResult] = {}
    assert arm.move_l(p["high"], 0.25, 1.2).ok
    out["arrived"] = arm.move_until_contact(p["free"], 0.1, 1.0, 15.0)
    assert arm.move_l(p["high"], 0.25, 1.2).ok and arm.move_l(p["above"], 0.25, 1.2).ok
    out["contact"] = arm.move_until_contact(p["into"], 0.05, 1.0, 15.0)
    assert arm.move_l(p["above"], 0.1, 1.0).ok
    out["held_up"] = arm.move_until_contact(p["into"], 0.05, 1.0, STALL_N)
    _recover(server, arm)
    assert arm.move_l(p["above"], 0.1, 1.0).ok
    done = threading.Event()

    def watch() -> None:  # the twin's watcher, on the RTDE stream: the planner learns of the box at the touch
        while not done.wait(0.001):
            if float(np.asarray(arm._receive().getActualTCPForce())[2]) > TOUCH_N:
                arm.planner.set_boxes([_behind(arm.actual_tcp_pose())])
                return

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    try:
        out["backoff_failed"] = arm.move_until_contact(p["into"], 0.05, 1.0, 15.0)
    finally:
        done.set()
        watcher.join(timeout=1.0)
        arm.planner.set_boxes(None)
    assert arm.move_l(p["above"], 0.1, 1.0).ok
    server.call("at_motion", 2, "protective_stop")  # the descent is motion 1, the back-off motion 2
    out["backoff_stopped"] = arm.move_until_contact(p["into"], 0.05, 1.0, 15.0)
    _recover(server, arm)
    assert arm.move_l(p["above"], 0.1, 1.0).ok
    return out


def test_urarm_on_the_emulated_cell_returns_the_twins_outcome_in_each_situation(cell: Any) -> None:
    server, arm, box = cell
    real = _urarm_outcomes(server, arm, box)
    twin = _twin_outcomes()
    for k, res in twin.items():  # the contract: same situation, same outcome
        assert real[k].guarded == res.guarded == Guarded(k), (k, real[k], res)
        assert (real[k].ok, real[k].contact) == (res.ok, res.contact), (k, real[k], res)
    assert real["held_up"].failure == MotionFailure.PROTECTIVE_STOP  # what a collision is on a controller
    stopped = real["backoff_stopped"]
    assert stopped.guarded == Guarded.BACKOFF_FAILED and stopped.failure == MotionFailure.PROTECTIVE_STOP
    assert stopped.contact and not stopped.ok


# --- what the skill does with each outcome (the twin) ------------------------------------------
def _pick(hidden: bool, force: float, fallen: bool = False) -> tuple[Any, Any, Any, Any]:
    """One pinch candidate on a lone box, tried by `try_pick`; ``hidden``: a heavy block the robot
    does not know of stands under finger A (it lands on it); ``fallen``: a box around the gripper
    enters the planner's obstacles as the arm stops at the contact."""
    from twin.sim import physics
    from twin.sim.compose import ObjectSpec
    from twin.sim.scenarios import Scenario
    from twin.sim.scene import Scene
    from twin.skill.grasp import GraspParams
    from twin.skill.grasp_rank import rank_grasps
    from twin.skill.pick import try_pick
    from twin.skill.skill import SkillParams, tcp_yaw

    z = physics.TABLE_TOP_Z
    specs = [ObjectSpec("box_00", (0.08, 0.076, 0.08), (0.5, 0.05, z + 0.041))]
    if hidden:  # a heavy block under finger A of the candidate below (its finger volume is centred at x 0.552)
        specs.append(ObjectSpec("hidden", (0.02, 0.05, 0.06), (0.558, 0.05, z + 0.031), mass=20.0))
    scene = Scene.build(specs, sleep=True)
    scene.settle()
    rig = Rig.from_scenario(Scenario("pick", 0, scene, "box_00", True, 0.0))
    box = scene.true_boxes(["box_00"])[0]
    g = next(c for c in rank_grasps(box, [], GraspParams(), tcp_yaw(rig.arm.actual_tcp_pose())) if c.feasible)
    assert g.fingers[0].centre[0] > 0.54  # finger A is the one over the hidden box
    arm = rig.arm
    if fallen:  # as the arm holds at the contact (a heavy block: the force jumps past 15 N within a step)
        hold = arm.hold

        def hold_and_learn() -> None:
            hold()
            if arm.obstacle_boxes is None:
                arm.obstacle_boxes = [_behind(arm.actual_tcp_pose())]

        arm.hold = hold_and_learn  # type: ignore[method-assign]
    seen: list[MotionResult] = []
    guarded = arm.move_until_contact

    def record(*a: Any, **k: Any) -> MotionResult:  # the real guarded move, its result kept for the assertion
        seen.append(guarded(*a, **k))
        return seen[-1]

    arm.move_until_contact = record  # type: ignore[method-assign]
    p = SkillParams(contact_force=force)
    attempt = try_pick(arm, rig.gripper, g, p, None, lambda _: None, z, float(box.pos[2] - 0.04))
    return attempt, seen[-1], rig, g


@pytest.mark.parametrize(("hidden", "force", "fallen", "end", "status", "reason"), [
    (False, 15.0, False, Guarded.ARRIVED, "picked", ""),
    (True, 15.0, False, Guarded.CONTACT, "descent_blocked", "descent_blocked"),
    (True, STALL_N, False, Guarded.HELD_UP, "descent_blocked", "held_up"),
    (True, 15.0, True, Guarded.BACKOFF_FAILED, "descent_blocked", "descent_blocked"),
], ids=["arrived-closes", "contact-shallow-backs-out", "held-up-backs-out", "backoff-failed-backs-out"])
def test_the_skill_acts_on_each_outcome(hidden: bool, force: float, fallen: bool, end: Guarded, status: str,
                                        reason: str) -> None:
    attempt, descent, rig, g = _pick(hidden, force, fallen)
    assert descent.guarded == end, descent
    assert (attempt.status, attempt.reason) == (status, reason), attempt
    held = rig.gripper.status().object_held
    if end == Guarded.ARRIVED:
        assert held  # closed on the object and lifted it
        return
    assert not held and rig.gripper.status().position_request[0] < 255  # never closed where it stopped
    pre = g.T_base_tcp[:3, 3] - 0.10 * g.approach  # backed out to the pre-grasp, free for the next candidate
    np.testing.assert_allclose(rig.arm.actual_tcp_pose()[:3], pre, atol=0.005)

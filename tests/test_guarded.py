"""The guarded move (``move_until_contact``): on the twin it stops within 5 mm of first contact at
the requested force; through the emulated controller the unmodified ur_rtde client runs the
same motion (zeroFtSensor, an asynchronous moveL, stopL on the TCP force) and stops at the same
place."""

from __future__ import annotations

import numpy as np
import pytest
from loopback import free_port, fresh_host
from requires import require

from twin.robot.contact import external_force
from twin.robot.pinch_model import volumes_at
from twin.sim import physics
from twin.sim.compose import ObjectSpec
from twin.sim.scenarios import Scenario
from twin.sim.scene import Scene
from twin.skill.rig import Rig

SIDE = 0.08
SPOT = (0.55, 0.25)  # an empty spot of the table


def _rig(objects: list[ObjectSpec]) -> Rig:
    scene = Scene.build(objects, sleep=True)
    settled, t = scene.settle()
    return Rig.from_scenario(Scenario("test", 0, scene, objects[0].name if objects else "", settled, t))


def _descend_on_box(force: float) -> tuple[Rig, float, float, object]:
    box = ObjectSpec("box_00", (SIDE, SIDE, SIDE), (0.5, 0.0, physics.TABLE_TOP_Z + SIDE / 2 + 0.0005))
    rig = _rig([box])
    rig.gripper.move(255, 255, 100)  # closed: the finger tips form one block under the TCP
    top = rig.scene.pos("box_00")[2] + SIDE / 2
    above = np.array([0.5, 0.0, top + 0.10, np.pi, 0.0, 0.0])
    assert rig.arm.move_l(above).ok
    peak = [0.0]
    rig.scene.controllers.append(lambda t: peak.__setitem__(
        0, max(peak[0], float(external_force(rig.scene.model, rig.scene.data, rig.arm.tool)[2]))))
    goal = above.copy()
    goal[2] = top - 0.03  # 3 cm into the box: only a contact can end this motion early
    res = rig.arm.move_until_contact(goal, 0.05, 1.0, force)
    return rig, top, peak[0], res


@pytest.mark.parametrize("force", [8.0, 20.0])
def test_guarded_descent_stops_within_5_mm_of_first_contact_at_the_requested_force(force):
    rig, top, peak, res = _descend_on_box(force)
    assert res.ok and res.contact, res
    first_contact_tcp_z = top + volumes_at(255).tip_z  # closed finger tips touch the top here
    stop = rig.arm.actual_tcp_pose()[2]
    assert abs(stop - first_contact_tcp_z) < 0.005, f"stopped {1000 * (stop - first_contact_tcp_z):.1f} mm off"
    assert force <= peak < 3.0 * force  # the threshold was reached, then the arm let go
    assert float(external_force(rig.scene.model, rig.scene.data, rig.arm.tool)[2]) < force
    np.testing.assert_allclose(rig.scene.pos("box_00")[:2], [0.5, 0.0], atol=0.002)  # not shoved away


def test_guarded_move_without_contact_reaches_its_goal():
    rig = _rig([ObjectSpec("box_00", (SIDE, SIDE, SIDE), (0.5, 0.0, physics.TABLE_TOP_Z + SIDE / 2))])
    goal = np.array([SPOT[0], SPOT[1], 0.0, np.pi, 0.0, 0.0])
    assert rig.arm.move_l(goal).ok
    goal[2] = -0.1
    res = rig.arm.move_until_contact(goal, 0.1, 1.0, 15.0)
    assert res.ok and not res.contact
    np.testing.assert_allclose(rig.arm.actual_tcp_pose()[:3], goal[:3], atol=0.002)


# --- the same motion through the emulated controller and the unmodified ur_rtde client -----
require("rtde_control")
HOST = fresh_host()


def test_ur_rtde_guarded_move_on_the_emulated_twin_stops_on_the_table():
    from hardware.drivers.ur_arm import URArm, URArmConfig
    from hardware.emulate.twin_server import TwinServerConfig, TwinServerProcess
    from twin.sim.physics import TABLE_TOP_Z

    cfg = TwinServerConfig("stack", 0, objects=1, host=HOST, modbus_port=free_port(HOST), state_port=free_port(HOST),
                           realtime_factor=2.5)
    with TwinServerProcess(cfg) as server, \
            URArm(URArmConfig(host=HOST, tcp_offset=(0, 0, 0.2185, 0, 0, 0), position_tol=0.003)) as arm:
        high = np.array([SPOT[0], SPOT[1], arm.actual_tcp_pose()[2], np.pi, 0.0, 0.0])
        above = np.array([SPOT[0], SPOT[1], TABLE_TOP_Z + 0.08, np.pi, 0.0, 0.0])
        assert arm.move_l(high, 0.25, 1.2).ok and arm.move_l(above, 0.25, 1.2).ok  # across above the stack, down
        goal = above.copy()
        goal[2] = TABLE_TOP_Z + 0.011  # the envelope's floor; the open finger tips reach 14.5 mm past the TCP
        res = arm.move_until_contact(goal, 0.05, 1.0, 15.0)
        assert res.ok and res.contact, res
        stop = arm.actual_tcp_pose()[2]
        # open finger tips (request 0) meet the table here; the back-off returns to first contact
        assert abs(stop - (TABLE_TOP_Z + volumes_at(0).tip_z)) < 0.005
        commands = server.info()["commands"]
        assert {8, 3, 33} <= set(commands)  # zero_ftsensor, movel (async), stopl — ur_rtde's ids
        assert arm.move_l(above, 0.25, 1.2).ok  # the arm takes commands after the contact

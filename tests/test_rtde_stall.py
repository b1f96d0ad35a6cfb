"""A UR controller that hangs at any stage of the RTDE handshake: the driver gives up within its
timeout with one line naming the stage (ur_rtde's constructors waited for good once the version
was answered).

The real controller emulator (`hardware.emulate.ur_controller`, in its own process, on a fresh
loopback address) with its fault injection ``rtde_stall_after``: after answering that package
type every RTDE session reads on and answers nothing. The client is the real driver
(`hardware.drivers.ur_arm.URArm.connect`, whose `hardware.drivers.probe.probe_rtde` speaks each
stage with the timeout before ur_rtde takes over).
"""

from __future__ import annotations

import time

import pytest
from loopback import fresh_host
from requires import require

from hardware.drivers.ur_arm import URArm, URArmConfig
from hardware.emulate.ur_controller import ControllerConfig, EmulatorProcess
from twin.errors import LinkError

require("rtde_control")

TIMEOUT_S = 1.0
# the stage after whose answer the controller hangs -> the stage the driver names
STAGES = {
    "V": "controller-version request",
    "v": "output set-up",
    "O": "start request",
    "S": "first data package (after the start)",
}


@pytest.mark.parametrize("stall_after", list(STAGES))
def test_a_controller_that_hangs_mid_handshake_fails_within_the_timeout(stall_after: str):
    host = fresh_host()
    with EmulatorProcess(ControllerConfig(host=host, rtde_stall_after=stall_after)):
        arm = URArm(URArmConfig(host=host, connect_timeout_s=TIMEOUT_S))
        t0 = time.monotonic()
        with pytest.raises(LinkError) as err:
            arm.connect()
        took = time.monotonic() - t0
    message = str(err.value)
    assert f"no answer to the {STAGES[stall_after]} within 1 s" in message and "\n" not in message, message
    assert took < 2 * TIMEOUT_S + 1.0, f"{took:.1f} s"  # the dashboard's greeting, then this stage's wait

"""Write hardware/examples/emulated_rtde_log.csv: a small ur_rtde file recording MADE BY THE
EMULATOR (not a real robot) — the kinematic UR5e emulator with an injected servo (latency 50 ms,
bandwidth 2 / 2.5 / 3 / 4 / 5 / 6 Hz), three move_j through ur_rtde, recorded at 125 Hz by
ur_rtde's own `startFileRecording`. Loopback 127.0.38.4. Usage: python scripts/make_example_rtde_log.py"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parents[1] / "hardware" / "examples" / "emulated_rtde_log.csv"
HOST = "127.0.38.4"


def main() -> None:
    import rtde_receive

    from hardware.drivers.ur_arm import URArm, URArmConfig
    from hardware.emulate.kinematic_arm import KinematicArmEmulator
    from hardware.emulate.ur_controller import ControllerConfig, EmulatorProcess
    from twin.robot.servo import ServoParams
    from twin.robot.ur_kinematics import HOME_Q

    servo = ServoParams(0.05, (2.0, 2.5, 3.0, 4.0, 5.0, 6.0))
    swing = np.array([0.3, -0.2, 0.25, 0.3, -0.35, 0.4])
    factory = functools.partial(KinematicArmEmulator, servo=servo)
    with EmulatorProcess(ControllerConfig(host=HOST), arm_factory=factory), URArm(URArmConfig(host=HOST)) as arm:
        rec = rtde_receive.RTDEReceiveInterface(HOST, 125.0, ["timestamp", "target_q", "actual_q"])
        rec.startFileRecording(str(OUT), ["timestamp", "target_q", "actual_q"])
        for k, q in enumerate([HOME_Q + swing, HOME_Q - 0.5 * swing, HOME_Q]):
            assert arm.move_j(q, 1.0 + 0.2 * k, 2.0).ok
        rec.stopFileRecording()
        rec.disconnect()
    print(OUT)


if __name__ == "__main__":
    main()

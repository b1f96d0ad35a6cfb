"""Two test sessions on one machine at once: every emulator draws its own free loopback address
(`tests/loopback.py`), so two `pytest` runs of the hardware tests side by side both pass — they
used to share fixed 127.0.x.y addresses, and the second run failed on "address in use" (6 of
``test_hardware_faults.py``'s tests errored). Slow: two full runs of two hardware modules."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from requires import require

require("rtde_control")
MODULES = ["tests/test_hardware_faults.py", "tests/test_rtde_emulator.py"]


@pytest.mark.slow
def test_two_pytest_runs_of_the_hardware_tests_at_the_same_time_both_pass(tmp_path: Path) -> None:
    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "MUJOCO_GL": "egl"}
    runs = [subprocess.Popen([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m", "not slow",
                              *MODULES], cwd=root, env=env, stdout=(tmp_path / f"run{k}.txt").open("w"),
                             stderr=subprocess.STDOUT) for k in range(2)]
    codes = [p.wait(timeout=900) for p in runs]
    logs = [(tmp_path / f"run{k}.txt").read_text() for k in range(2)]
    assert codes == [0, 0], "\n".join(log[-1500:] for log in logs)
    assert all(" passed" in log and "error" not in log.lower().split("passed")[-1] for log in logs)

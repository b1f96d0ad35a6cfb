"""`policies.worker_pool`: the local backend's processes give the records one process gives, a
worker that dies mid-task ends the run with one error (Pool waited for its answer for ever), and
an interrupt stops every worker at once."""

from __future__ import annotations

import os
import time

import pytest

from policies.worker_pool import WorkerDied, run_pool


def _init(cfg: int) -> None:
    os.environ["POOL_TEST_CFG"] = str(cfg)


def _square(task: int) -> tuple[int, int, str]:
    return task, task * task, os.environ.get("POOL_TEST_CFG", "")


def _die_on_three(task: int) -> int:
    if task == 3:
        os._exit(9)  # a worker killed mid-task (out of memory, a crash in C)
    time.sleep(0.05)
    return task


def _sleep(task: int) -> int:
    """Records this worker's pid in the folder `_init` was given, then works for a minute."""
    with open(os.path.join(os.environ["POOL_TEST_CFG"], str(os.getpid())), "w"):
        pass
    time.sleep(60)
    return task


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_every_task_once_with_the_initialised_config():
    got: list[tuple[int, int, str]] = []
    run_pool(2, _init, 7, _square, list(range(12)), got.append)
    assert sorted(got) == [(k, k * k, "7") for k in range(12)]


def test_a_worker_that_dies_mid_task_is_one_error_not_a_hang():
    got: list[int] = []
    t0 = time.monotonic()
    with pytest.raises(WorkerDied, match=r"exit code 9\) while it ran 3"):
        run_pool(2, _init, 0, _die_on_three, list(range(8)), got.append)
    assert time.monotonic() - t0 < 30 and 3 not in got


def test_an_interrupt_stops_the_workers_at_once(tmp_path):
    """A KeyboardInterrupt in the parent (Ctrl-C, or SIGTERM via twin.cli) while both workers are
    busy for a minute: the run ends within seconds and both workers are gone."""
    import signal

    def interrupt(*_: object) -> None:
        raise KeyboardInterrupt

    t0 = time.monotonic()
    signal.signal(signal.SIGALRM, interrupt)
    signal.setitimer(signal.ITIMER_REAL, 8.0)  # after the workers started their minute (imports included)
    try:
        with pytest.raises(KeyboardInterrupt):
            run_pool(2, _init, str(tmp_path), _sleep, [1, 2, 3], lambda _: None)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, signal.SIG_DFL)
    assert time.monotonic() - t0 < 30
    pids = [int(p.name) for p in tmp_path.iterdir()]
    assert len(pids) == 2
    deadline = time.monotonic() + 10
    while not all(_gone(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert all(_gone(p) for p in pids)

"""Ray as the execution backend, on a two-node cluster kept on loopback inside the test: an
evaluation gives the same per-trial records as the local backend, a worker killed mid-trial is
retried and recorded once, an interrupted run resumes to the same records, and the Ray-backed
VecEnv steps exactly like SB3's local vector env and trains and resumes."""

from __future__ import annotations

import functools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from requires import require

from policies.evaluation import EvalConfig, run_all
from twin.cli import main

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # Ray on 127.0.0.1 only (FACTS.md)
os.environ.setdefault("RAY_worker_niceness", "0")  # workers at the test's priority, not Ray's 15 (busy machines)
ray = require("ray")
VOLATILE = {"wall_time_s", "starts", "traceback"}  # machine timing, and who ran it


@pytest.fixture(scope="module")
def cluster():
    from ray.cluster_utils import Cluster

    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    c.add_node(num_cpus=1)
    c.wait_for_nodes()
    yield c
    c.shutdown()


def _stable(records: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in VOLATILE} for r in records]


def _eval(out: Path, *extra: str) -> int:
    return main(["eval", "--scenarios", "stack,clutter", "--policies", "random,geometric", "--trials", "1",
                 "--mode", "delete", "--seed", "1000", "--out", str(out), "--json", *extra])


def _trials(out: Path) -> list[dict]:
    return json.loads((out / "results.json").read_text())["trials"]


@pytest.mark.slow  # ~100 s (an evaluation run twice); the cluster's other tests stay in the default run
def test_two_node_cluster_gives_the_local_backend_records(cluster, tmp_path, capsys):
    assert _eval(tmp_path / "local") == 0
    assert _eval(tmp_path / "ray", "--backend", "ray", "--address", cluster.address) == 0
    capsys.readouterr()
    local, remote = _trials(tmp_path / "local"), _trials(tmp_path / "ray")
    assert len(local) == len(remote) == 4 and not any(r.get("error") for r in local + remote)
    assert _stable(local) == _stable(remote)
    assert all(r["starts"] == 1 for r in remote)
    nodes = [n for n in ray.nodes() if n["Alive"]] if ray.is_initialized() else None
    assert nodes is None or len(nodes) == 2


def test_a_worker_killed_mid_trial_is_retried_and_recorded_once(cluster):
    from policies.backends import RayBackend

    cfg = EvalConfig(("stack",), ("random",), 2, mode="delete", fault_kill_once="stack|random|1")
    records = run_all(cfg, 1, progress=False, backend=RayBackend(cluster.address))
    assert [r["trial"] for r in records] == [0, 1] and not any(r.get("error") for r in records)
    assert [r["starts"] for r in records] == [1, 2]  # the killed trial ran again, once more
    clean = run_all(EvalConfig(("stack",), ("random",), 2, mode="delete"), 1, progress=False)
    assert _stable(records) == _stable(clean)


def test_an_interrupted_run_resumes_to_the_records_of_an_uninterrupted_one(tmp_path):
    args = [sys.executable, "-m", "twin.cli", "eval", "--scenarios", "stack", "--policies", "random,geometric",
            "--trials", "3", "--mode", "delete", "--seed", "1000", "--json"]
    env = {**os.environ, "MUJOCO_GL": "egl"}
    out = tmp_path / "interrupted"
    proc = subprocess.Popen([*args, "--out", str(out)], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    log = out / "trials.jsonl"
    for _ in range(6000):  # until two trials are in the log (bounded: 6000 polls)
        if log.exists() and len(log.read_text().splitlines()) >= 2:
            break
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode in (130, 0), err  # interrupted (or it had just finished)
    partial = len(log.read_text().splitlines())
    assert partial >= 2 and not (proc.returncode == 130 and (out / "results.json").exists())
    again = subprocess.run([*args, "--out", str(out)], env=env, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    whole = subprocess.run([*args, "--out", str(tmp_path / "whole")], env=env, capture_output=True, text=True,
                           timeout=600)
    assert whole.returncode == 0, whole.stderr
    assert json.loads(again.stdout)["resumed"] == partial
    assert _stable(_trials(out)) == _stable(_trials(tmp_path / "whole"))
    assert len(log.read_text().splitlines()) == 6  # every trial once


def test_sigterm_during_an_embedded_ray_eval_is_one_line_and_exit_130(cluster, tmp_path):
    """``ray.init`` installs the core worker's native SIGTERM handler (a native stack dump and
    exit -6 before); the CLI's handlers are put back after it. The embedded instance is a new
    one even while another cluster runs on this machine (`cluster`: ``ray.init()`` joined it
    and refused ``num_cpus``, a ValueError traceback)."""
    out = tmp_path / "e"
    proc = subprocess.Popen([sys.executable, "-m", "twin.cli", "eval", "--backend", "ray", "--workers", "2",
                             "--scenarios", "stack", "--policies", "random", "--trials", "40", "--mode", "delete",
                             "--out", str(out), "--json"], env={**os.environ, "MUJOCO_GL": "egl"},
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    log = out / "trials.jsonl"
    for _ in range(6000):  # until two trials are in the log (bounded: 6000 polls of 0.05 s)
        if (log.exists() and len(log.read_text().splitlines()) >= 2) or proc.poll() is not None:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["clutternav eval: interrupted"], err
    assert not (out / "results.json").exists()


def test_a_different_configuration_in_the_same_folder_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    base = ["eval", "--scenarios", "stack", "--policies", "random", "--mode", "delete", "--out", str(out)]
    assert main([*base, "--trials", "2", "--json"]) == 0
    capsys.readouterr()
    assert main([*base, "--trials", "1"]) == 2  # fewer trials than the folder holds
    err = capsys.readouterr().err
    assert "different configuration" in err and "trials: 2 there, 1 now" in err and len(err.strip().splitlines()) == 1
    assert main([*base, "--trials", "2", "--seed", "5"]) == 2
    assert "seed0: 1000 there, 5 now" in capsys.readouterr().err


def test_a_run_extended_to_more_trials_equals_the_longer_run(tmp_path, capsys):
    """Trial k is scenario seed seed0 + k: three trials after two are the run of three."""
    args = ["eval", "--scenarios", "stack", "--policies", "random", "--mode", "delete", "--json"]
    assert main([*args, "--trials", "2", "--out", str(tmp_path / "a")]) == 0
    capsys.readouterr()
    assert main([*args, "--trials", "3", "--out", str(tmp_path / "a")]) == 0
    assert json.loads(capsys.readouterr().out)["resumed"] == 2
    assert main([*args, "--trials", "3", "--out", str(tmp_path / "b")]) == 0
    assert _stable(_trials(tmp_path / "a")) == _stable(_trials(tmp_path / "b"))
    assert json.loads((tmp_path / "a" / "config.json").read_text())["trials"] == 3


def test_an_unreachable_address_fails_fast_with_one_line(capsys, tmp_path):
    t0 = time.perf_counter()
    code = main(["eval", "--scenarios", "stack", "--policies", "random", "--trials", "1", "--mode", "delete",
                 "--backend", "ray", "--address", "127.0.0.1:1", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "127.0.0.1:1 unreachable" in err and len(err.splitlines()) == 1
    assert time.perf_counter() - t0 < 30  # the connect timeout is 10 s
    assert not (tmp_path / "x").exists()  # refused before anything was written


class _Peer:
    """A TCP peer on 127.0.0.1 that accepts and then sends ``reply`` (nothing: stays silent)."""

    def __init__(self, reply: bytes) -> None:
        import socket
        import threading

        self.sock = socket.create_server(("127.0.0.1", 0))
        self.address = f"127.0.0.1:{self.sock.getsockname()[1]}"
        self.reply, self.held = reply, []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.held.append(conn)
            if self.reply:
                conn.sendall(self.reply)

    def close(self) -> None:
        self.sock.close()
        for c in self.held:
            c.close()


def test_a_silent_or_foreign_peer_at_the_address_fails_within_the_timeout(capsys, tmp_path):
    from policies.ray_cluster import check_reachable
    from twin.errors import UsageError

    silent = _Peer(b"")
    try:
        t0 = time.perf_counter()
        with pytest.raises(UsageError, match=r"accepted but sent nothing within 0\.5 s"):
            check_reachable(silent.address, 0.5)
        assert time.perf_counter() - t0 < 5
    finally:
        silent.close()
    foreign = _Peer(b"+OK redis-like greeting\r\n")  # answers, but not as a gRPC server
    try:
        code = main(["eval", "--scenarios", "stack", "--policies", "random", "--trials", "1", "--mode", "delete",
                     "--backend", "ray", "--address", foreign.address, "--out", str(tmp_path / "x")])
    finally:
        foreign.close()
    err = capsys.readouterr().err.strip()
    assert code == 2 and "does not answer as a Ray head (gRPC)" in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "x").exists()


def test_ray_vec_env_steps_like_the_local_vector_env_and_trains(cluster, tmp_path):
    from stable_baselines3.common.monitor import Monitor

    from policies.ray_cluster import connect
    from policies.sac import make_vec_env, train
    from twin.rl.env import RemovalEnv

    env_fn = functools.partial(RemovalEnv, mode="delete", scenarios=("stack",), max_steps=6)
    with connect(cluster.address, 2):
        ray_vec = make_vec_env(env_fn, 2, None, backend="ray")
        local = make_vec_env(env_fn, 2, None)
        try:
            for vec in (ray_vec, local):
                vec.seed(7)
            o_r, o_l = ray_vec.reset(), local.reset()
            np.testing.assert_array_equal(o_r, o_l)
            rng = np.random.default_rng(0)
            ends = 0
            for _ in range(14):
                act = rng.uniform(-1, 1, (2, *ray_vec.action_space.shape)).astype(np.float32)
                (o_r, r_r, d_r, i_r), (o_l, r_l, d_l, i_l) = ray_vec.step(act), local.step(act)
                np.testing.assert_array_equal(o_r, o_l)
                np.testing.assert_array_equal(r_r, r_l)
                np.testing.assert_array_equal(d_r, d_l)
                for a, b in zip(i_r, i_l, strict=True):
                    assert a["slot"] == b["slot"] and ("terminal_observation" in a) == ("terminal_observation" in b)
                ends += int(d_r.sum())
            assert ends > 0  # auto-reset exercised
            assert ray_vec.get_attr("mode") == ["delete", "delete"]
            assert ray_vec.env_is_wrapped(Monitor) == [True, True]
            assert ray_vec.env_method("choose", np.ones(40, np.float32), indices=[0])[0] >= 0
        finally:
            ray_vec.close()
            local.close()
        out = tmp_path / "c.pt"
        train(env_fn, 24, n_envs=2, out=out, checkpoint_every=12, log_dir=tmp_path / "log", progress=False,
              learning_starts=8, batch_size=8, backend="ray")
        ckpt = tmp_path / "log" / "checkpoints" / "sac_24_steps.zip"
        assert out.is_file() and ckpt.is_file() and (tmp_path / "log" / "progress.csv").is_file()
        train(env_fn, 32, n_envs=2, out=out, checkpoint_every=12, log_dir=tmp_path / "log", progress=False,
              learning_starts=8, batch_size=8, backend="ray", resume_from=ckpt)
        assert (tmp_path / "log" / "checkpoints" / "sac_32_steps.zip").is_file()


def test_labels_on_the_cluster_equal_the_local_ones(cluster, tmp_path, capsys):
    from twin.rl.label_store import read_labels

    args = ["labels", "--scenarios", "covered", "--scenes", "2", "--depth", "1", "--behaviours", "random",
            "--seed", "300", "--json"]
    assert main([*args, "--out", str(tmp_path / "local")]) == 0
    assert main([*args, "--out", str(tmp_path / "ray"), "--backend", "ray", "--address", cluster.address]) == 0
    capsys.readouterr()
    a, b = read_labels([tmp_path / "local"], "paper"), read_labels([tmp_path / "ray"], "paper")
    assert a.labelled.sum() == b.labelled.sum() >= 2
    for k in ("obs", "labelled", "success", "reward", "progress"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)

"""Signals, full disks and silent peers: the CLI ends with one line and leaves no temporary file.

* SIGTERM during ``demo --rrd`` and during ``eval`` ends them like Ctrl-C (exit 130) with no
  ``*.tmp`` left and no partial result set; Ctrl-C to the process group of an ``eval --workers 2``
  is one line (the pool's workers ignore SIGINT and print no traceback).
* A full disk: a Rerun recording onto a tiny tmpfs (root only) fails with one line, bounded;
  the figures (three PNGs) and a critic (.pt + .json) are written as sets: a full disk leaves the
  earlier set whole;
  the eval result set written through a ``/dev/full`` writer (injected at `twin.io`'s one
  temp-file entry point) leaves the earlier result set whole.
* A TCP peer on 127.0.0.1 that accepts and never answers (world-state service, dashboard,
  RTDE) makes ``run`` fail within its ``--timeout``.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from twin.cli import main

ENV = {**os.environ, "MUJOCO_GL": "egl"}


def _cli(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "twin.cli", *args], env=ENV, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)


def _wait_for(cond, proc: subprocess.Popen[str], limit_s: float = 120.0) -> None:
    t_end = time.monotonic() + limit_s
    while time.monotonic() < t_end and proc.poll() is None:
        if cond():
            return
        time.sleep(0.05)
    proc.kill()
    raise AssertionError(f"condition not reached (exit {proc.poll()}): {proc.communicate()[1][-2000:]}")


def _temps(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.name.endswith(".tmp") or ".tmp" in p.name]


def test_sigterm_during_demo_recording_leaves_no_temp_file(tmp_path):
    rrd = tmp_path / "d.rrd"
    proc = _cli("demo", "--scenario", "stack", "--seed", "1", "--max-steps", "3", "--source", "truth",
                "--rrd", str(rrd))
    _wait_for(lambda: (tmp_path / "d.rrd.tmp").exists(), proc)
    time.sleep(0.5)  # in the middle of the episode
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["clutternav demo: interrupted"], err
    assert list(tmp_path.iterdir()) == []


def test_sigterm_during_eval_leaves_no_temp_file_and_no_partial_results(tmp_path):
    out = tmp_path / "e"
    proc = _cli("eval", "--scenarios", "stack", "--policies", "random", "--trials", "200", "--mode", "delete",
                "--out", str(out), "--json")
    log = out / "trials.jsonl"
    _wait_for(lambda: log.exists() and len(log.read_text().splitlines()) >= 1, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "clutternav eval: interrupted"
    assert _temps(tmp_path) == []
    assert sorted(p.name for p in out.iterdir()) == ["config.json", "trials.jsonl"]  # resumable, no results.*


def _dev_full_for(monkeypatch, name: str) -> None:
    """Temp files of ``name`` become symlinks to /dev/full: every write there fails with ENOSPC."""
    import twin.io as tio

    real = tio._temp_beside

    def temp(p: Path) -> Path:
        tmp = real(p)
        if p.name == name:
            tmp.unlink()
            tmp.symlink_to("/dev/full")
        return tmp

    monkeypatch.setattr(tio, "_temp_beside", temp)


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_full_disk_while_writing_results_keeps_the_earlier_set_whole(tmp_path, monkeypatch, capsys):
    out = tmp_path / "e"
    args = ["eval", "--scenarios", "stack", "--policies", "random", "--trials", "1", "--mode", "delete",
            "--out", str(out), "--json"]
    assert main(args) == 0
    capsys.readouterr()
    names = ("results.json", "results.csv", "results.md", "results.png")
    before = {n: (out / n).read_bytes() for n in names}
    _dev_full_for(monkeypatch, "results.png")  # the last file of the set fails
    assert main(["eval", "--report", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no space left" in err[0], err
    assert {n: (out / n).read_bytes() for n in names} == before  # json/csv/md were not replaced alone
    assert _temps(tmp_path) == []


def test_written_files_follow_the_umask(tmp_path):
    from twin.io import atomic_path, write_json

    old = os.umask(0o027)
    try:
        write_json(tmp_path / "a.json", {"x": 1})
        with atomic_path(tmp_path / "b.txt") as tmp:
            tmp.write_text("b")
    finally:
        os.umask(old)
    assert {p.name: p.stat().st_mode & 0o777 for p in tmp_path.iterdir()} == {"a.json": 0o640, "b.txt": 0o640}


@pytest.fixture
def tiny_fs(tmp_path):
    """A 3 MiB tmpfs (root can mount one); skipped elsewhere."""
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mnt)],
                                           capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def test_recording_onto_a_full_disk_fails_in_bounded_time_with_one_line(tiny_fs):
    filler = tiny_fs / "filler"
    filler.write_bytes(b"\0" * (3 * 2**20 - 160 * 1024))  # 160 KiB left; a pyramid recording is ~500 KiB
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "twin.cli", "scene", "--scenario", "pyramid", "--rrd",
                        str(tiny_fs / "s.rrd")], env={**ENV, "CLUTTERNAV_MIN_FREE_BYTES": "0"},  # no pre-check
                       capture_output=True, text=True, timeout=120)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "no space left" in lines[0], r.stderr[-2000:]
    assert time.monotonic() - t0 < 60
    assert sorted(p.name for p in tiny_fs.iterdir()) == ["filler"]


# -- silent peers -----------------------------------------------------------------------------------


class _Peer:
    """Listens on 127.0.0.1:<port>; answers as told (None: accepts and never answers)."""

    def __init__(self, answer=None) -> None:
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.answer, self.accepted_at, self.conns = answer, [], []
        threading.Thread(target=self._loop, daemon=True).start()

    def _loop(self) -> None:
        while True:
            try:
                c, _ = self.sock.accept()
            except OSError:
                return
            self.accepted_at.append(time.monotonic())
            self.conns.append(c)
            if self.answer is not None:
                threading.Thread(target=self.answer, args=(c,), daemon=True).start()

    def close(self) -> None:
        self.sock.close()
        for c in self.conns:
            c.close()


def _state_service(conn: socket.socket) -> None:
    info = {"objects": ["box_00"], "target": "box_00", "realtime_factor": 1.0, "scenario": "stack", "seed": 0}
    with conn.makefile("rb") as f:
        for _ in f:
            conn.sendall((json.dumps(info) + "\n").encode())


def _greeting(conn: socket.socket) -> None:
    conn.sendall(b"Connected: Universal Robots Dashboard Server\n")


@pytest.mark.parametrize("silent", ["state", "dashboard", "rtde"])
def test_a_peer_that_accepts_and_never_answers_fails_within_the_timeout(silent, monkeypatch, capsys):
    import hardware.drivers.ur_arm as ur_arm

    state = _Peer(None if silent == "state" else _state_service)
    dash = _Peer(None if silent == "dashboard" else _greeting)
    rtde = _Peer()  # never answers the protocol-version request
    script = _Peer()
    monkeypatch.setattr(ur_arm, "DASHBOARD_PORT", dash.port)
    monkeypatch.setattr(ur_arm, "RTDE_PORT", rtde.port)
    monkeypatch.setattr(ur_arm, "SCRIPT_PORT", script.port)
    timeout = 1.0
    try:
        code = main(["run", "--robot", "127.0.0.1", "--gripper", "127.0.0.1", "--gripper-port", str(script.port),
                     "--camera", "twin", "--state-port", str(state.port), "--policy", "random",
                     "--timeout", str(timeout)])
        done = time.monotonic()
    finally:
        for p in (state, dash, rtde, script):
            p.close()
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "within" in err[0], err
    peer = {"state": state, "dashboard": dash, "rtde": rtde}[silent]
    assert peer.accepted_at, "the silent peer was never reached"
    assert done - peer.accepted_at[-1] < timeout + 0.5  # bounded by --timeout, not by a hang


_INFO = {"objects": ["box_00"], "target": "box_00", "realtime_factor": 1.0, "scenario": "stack", "seed": 0}


def _answering(reply: bytes, drip_s: float = 0.0):
    """A world-state service that answers every request with ``reply`` (a byte each ``drip_s``)."""
    def serve(conn: socket.socket) -> None:
        try:
            with conn.makefile("rb") as f:
                for _ in f:
                    for k in range(len(reply)) if drip_s else [None]:
                        conn.sendall(reply if k is None else reply[k:k + 1])
                        if drip_s:
                            time.sleep(drip_s)
        except OSError:  # the client gave up and closed: what it should do
            pass
    return serve


@pytest.mark.parametrize("reply, drip_s, names", [
    ((json.dumps(_INFO) + "\n").encode(), 0.1, "no answer to 'info' within 1 s"),
    ((json.dumps({**_INFO, "seed": -1}) + "\n").encode(), 0.0, "field 'seed' must be in 0..4294967295, got -1"),
    ((json.dumps({**_INFO, "bytes": 10**12}) + "\n").encode(), 0.0, "a payload of 1000000000000 bytes announced"),
    ((json.dumps({**_INFO, "objects": "box_00"}) + "\n").encode(), 0.0, "field 'objects' must be a list"),
], ids=["drips a byte every 0.1 s", "seed -1", "a terabyte payload", "objects as text"])
def test_a_state_service_that_drips_or_lies_is_one_line_within_the_timeout(reply, drip_s, names, capsys):
    state = _Peer(_answering(reply, drip_s))
    timeout = 1.0
    try:
        t0 = time.monotonic()
        code = main(["run", "--robot", "127.0.0.1", "--gripper", "127.0.0.1", "--camera", "twin",
                     "--state-port", str(state.port), "--policy", "random", "--timeout", str(timeout)])
        elapsed = time.monotonic() - t0
    finally:
        state.close()
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and names in err[0], err
    assert elapsed < timeout + 5  # the whole answer is bounded by --timeout (plus the command's start-up)


def test_a_full_disk_is_reported_before_the_work(tiny_fs, capsys):
    (tiny_fs / "filler").write_bytes(b"\0" * (3 * 2**20 - 100 * 1024))
    assert main(["scene", "--scenario", "stack", "--rrd", str(tiny_fs / "s.rrd")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--rrd" in err[0] and "no space left" in err[0], err
    assert sorted(p.name for p in tiny_fs.iterdir()) == ["filler"]


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_full_disk_while_writing_figures_keeps_the_earlier_set_whole(tmp_path, monkeypatch, capsys):
    from tests.bad_files import STEP

    episode = tmp_path / "ep.json"
    episode.write_text(json.dumps({"scenario": "stack", "seed": 1, "steps": [STEP, STEP]}))
    out = tmp_path / "figs"
    assert main(["figures", str(episode), "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    episode.write_text(json.dumps({"scenario": "stack", "seed": 1, "steps": [STEP]}))  # other figures now
    _dev_full_for(monkeypatch, "fig9_score_S.png")  # the last of the three fails
    capsys.readouterr()
    assert main(["figures", str(episode), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("no space left on the device") and len(err.splitlines()) == 1, err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # no new fig7/fig8 beside an old fig9
    fresh = tmp_path / "fresh"
    assert main(["figures", str(episode), "--out", str(fresh)]) == 2
    assert not fresh.exists()  # the folder this run made is gone again


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_full_disk_while_saving_a_critic_keeps_the_earlier_pair_whole(tmp_path, monkeypatch):
    import torch

    from policies.critic import Critic
    from policies.weights import CriticMeta, load_critic, save_critic
    from twin.errors import UsageError

    critic = Critic(8, 3, (16, 16))
    meta = CriticMeta(8, 3, (16, 16))
    path = save_critic(tmp_path / "c.pt", critic, meta)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    with torch.no_grad():
        for p in critic.parameters():
            p.add_(1.0)  # a different critic
    _dev_full_for(monkeypatch, "c.json")  # the .pt is written, its sidecar is not
    with pytest.raises(UsageError, match="no space left on the device"):
        save_critic(path, critic, meta)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before  # the old pair, whole, and nothing else
    load_critic(path)


def test_ctrl_c_with_two_workers_is_one_line_and_no_worker_traceback(tmp_path):
    """Ctrl-C at a terminal signals the whole process group: the pool's workers too. The run
    ends within 60 s of it (`policies.worker_pool`; with multiprocessing.Pool it once did not end
    within 180 s on a loaded machine: its terminate waits on a lock and a pipe the workers share)."""
    out = tmp_path / "e"
    proc = subprocess.Popen([sys.executable, "-m", "twin.cli", "eval", "--scenarios", "stack", "--policies", "random",
                             "--trials", "200", "--mode", "delete", "--workers", "2", "--out", str(out), "--json"],
                            env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)  # its own process group, as a shell job has
    log = out / "trials.jsonl"
    _wait_for(lambda: log.exists() and len(log.read_text().splitlines()) >= 2, proc)
    os.killpg(proc.pid, signal.SIGINT)
    t0 = time.monotonic()
    _, err = proc.communicate(timeout=180)
    assert time.monotonic() - t0 < 60, f"{time.monotonic() - t0:.0f} s from the Ctrl-C to the exit"
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["clutternav eval: interrupted"], err
    assert _temps(tmp_path) == []


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_full_disk_while_writing_critic_eval_results_keeps_the_earlier_set_whole(tmp_path, monkeypatch, capsys):
    labels = Path(__file__).parent / "data" / "labels_small"
    weights = Path(__file__).parent.parent / "policies" / "weights"
    two = f"{weights / 'critic_delete_extended.pt'},{weights / 'critic_physical_set.pt'}"  # both read extended
    out = tmp_path / "v"
    argv = ["critic-eval", "--labels", str(labels), "--weights", two, "--out", str(out), "--json"]
    assert main(argv) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert sorted(before) == ["critic_delete_extended_labels.json", "critic_physical_set_labels.json"]
    (out / "critic_delete_extended_labels.json").write_text("{}")  # mark the earlier set
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    _dev_full_for(monkeypatch, "critic_physical_set_labels.json")  # the second file of the set fails
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("no space left on the device") and len(err.splitlines()) == 1, err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # the first file was not replaced alone


def test_dataset_export_onto_a_full_disk_leaves_no_partial_folder(tiny_fs):
    """`dataset export` stages the whole dataset beside ``--out``: a disk that fills in the middle
    (the committed 0.75 MB dataset into the ~0.5 MiB left) is one line, exit 2, no folder."""
    src = Path(__file__).parent / "data" / "dataset_offset"
    (tiny_fs / "filler").write_bytes(b"\0" * (3 * 2**20 - 512 * 1024))
    r = subprocess.run([sys.executable, "-m", "twin.cli", "dataset", "export", str(src), "--out",
                        str(tiny_fs / "ds")], env={**ENV, "CLUTTERNAV_MIN_FREE_BYTES": "0"},  # no pre-check
                       capture_output=True, text=True, timeout=300)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "no space left" in lines[0], r.stderr[-2000:]
    assert sorted(p.name for p in tiny_fs.iterdir()) == ["filler"]  # no ds, no staging folder


def test_a_command_started_with_stdout_closed_is_one_line_and_exit_2():
    """File descriptor 1 closed before the process starts (``cmd >&-``): Python has no
    ``sys.stdout``; the result cannot be written, which is said in one line (was an AttributeError)."""
    data = Path(__file__).parent / "data" / "dataset_offset"
    for extra in ([], ["--json"]):
        proc = subprocess.run([sys.executable, "-m", "twin.cli", "dataset", "inspect", str(data), *extra],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, timeout=120,
                              preexec_fn=lambda: os.close(1))
        err = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(err) == 1 and "stdout is not open" in err[0], proc.stderr

"""Open a recording in Rerun's web viewer under headless Chromium and save a screenshot (PNG).

What a user sees when they open the file: the recording's own blueprint, in the web viewer that
ships with rerun-sdk (``rerun RRD --serve-web``), rendered by Chromium's software WebGL
(SwiftShader; no GPU, no display), driven over the DevTools protocol (``websockets``): load the
page, wait ``--wait`` s of wall time, capture. The viewer starts playing from the beginning of
the timeline, so the picture shows the first seconds of the episode.

    python benchmarks/screenshot_recording.py runs/demo.rrd docs/img/demo_rerun.png

Needs Debian's ``chromium`` package (``apt-get install -y chromium``) and about a minute on two
busy cores. Prints the wall time and the screenshot's size. The screenshot is written to a
temporary file beside the output and renamed onto it (never a half-written PNG); the viewer
server and Chromium are stopped by their process groups whatever happens.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import itertools
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request
from pathlib import Path
from typing import Any


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_http(url: str, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            with urllib.request.urlopen(url, timeout=2):
                return
        except OSError:
            time.sleep(0.3)
    raise SystemExit(f"the Rerun web viewer did not answer at {url} within {timeout_s:.0f} s")


_IDS = itertools.count(1)


def _cdp(ws: Any, method: str, **params: Any) -> dict[str, Any]:
    """One Chrome DevTools Protocol call on the page's socket; returns its result."""
    call_id = next(_IDS)
    ws.send(json.dumps({"id": call_id, "method": method, "params": params}))
    while True:
        msg = json.loads(ws.recv())
        if msg.get("id") == call_id:
            if "error" in msg:
                raise SystemExit(f"chromium: {method} failed: {msg['error']}")
            return dict(msg.get("result", {}))


def screenshot(rrd: Path, out: Path, width: int, height: int, wait_s: float) -> float:
    from websockets.sync.client import connect

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    rerun = shutil.which("rerun", path=os.pathsep.join([str(Path(sys.executable).parent), os.environ["PATH"]]))
    if chromium is None:
        raise SystemExit("no chromium on PATH: apt-get install -y chromium")
    if rerun is None:
        raise SystemExit("no rerun executable beside this Python (pip install rerun-sdk)")
    if not rrd.is_file():
        raise SystemExit(f"no recording at {rrd}")
    web, grpc, devtools = free_port(), free_port(), free_port()
    env = {**os.environ, "BROWSER": "true"}  # never let rerun open a browser of its own
    procs = [subprocess.Popen([rerun, str(rrd), "--serve-web", "--web-viewer-port", str(web), "--port", str(grpc),
                               "--renderer", "webgl"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
                              start_new_session=True)]  # its own group: the launcher execs a child viewer
    tmp = out.with_name(f".{out.name}.tmp.png")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as profile:
        try:
            procs.append(subprocess.Popen(
                [chromium, "--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--hide-scrollbars", f"--window-size={width},{height}", f"--remote-debugging-port={devtools}",
                 f"--user-data-dir={profile}", "about:blank"],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))
            wait_http(f"http://127.0.0.1:{web}", 30.0)
            wait_http(f"http://127.0.0.1:{devtools}/json/version", 30.0)
            with urllib.request.urlopen(f"http://127.0.0.1:{devtools}/json/list", timeout=5) as r:
                page = next(t for t in json.load(r) if t.get("type") == "page")
            source = urllib.parse.quote(f"rerun+http://127.0.0.1:{grpc}/proxy", safe="")
            with connect(page["webSocketDebuggerUrl"], max_size=None, open_timeout=10) as ws:
                _cdp(ws, "Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1,
                     mobile=False)
                _cdp(ws, "Page.navigate", url=f"http://127.0.0.1:{web}/?url={source}&renderer=webgl")
                time.sleep(wait_s)  # wall time: the viewer's wasm loads, the recording streams in, it renders
                shot = _cdp(ws, "Page.captureScreenshot", format="png")
            tmp.write_bytes(base64.b64decode(shot["data"]))
            os.replace(tmp, out)
        finally:
            tmp.unlink(missing_ok=True)
            for proc in reversed(procs):  # each started in its own session: stop its whole group
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGTERM)
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    with contextlib.suppress(ProcessLookupError):
                        os.killpg(proc.pid, signal.SIGKILL)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rrd", type=Path)
    ap.add_argument("out", type=Path, help="PNG to write")
    ap.add_argument("--width", type=int, default=1600)
    ap.add_argument("--height", type=int, default=1000)
    ap.add_argument("--wait", type=float, default=45.0, help="s of wall time for the viewer to load and render")
    args = ap.parse_args()
    if args.out.suffix != ".png" or not args.out.parent.is_dir():
        raise SystemExit(f"output {args.out} must be a .png in an existing folder")
    wall = screenshot(args.rrd, args.out, args.width, args.height, args.wait)
    print(f"{args.rrd} -> {args.out} ({args.out.stat().st_size / 1024:.0f} KiB) in {wall:.0f} s wall")


if __name__ == "__main__":
    main()

"""Screenshots of every tab of the Rerun view, as a person sees it in Rerun's web viewer.

    python tools/rrd_screenshots.py RUN/bus.log --out DIR [--at S] [--tab T ...] [--wait S]
        [--size WxH]

For each tab of the default blueprint (``firmware_py.monitor.rerun_sink.TABS``, or those named
with ``--tab``):

1. the bus log decoded up to ``--at`` seconds of bus time (``exo viz LOG --until S --tab T
   --save``), so that the viewer, which opens at a recording's latest time, shows that moment
   with that tab in front (the force-over-shank panel: the stride under way there);
2. Rerun's own web viewer serving it (``rerun --serve-web FILE.rrd``, on free local ports);
3. Debian's Chromium, headless, with software WebGL (SwiftShader), driven over the Chrome
   DevTools protocol (``websocket-client``): it opens the viewer, waits ``--wait`` seconds of
   wall clock for the WASM viewer to load (a virtual-time budget does not wait for it), then
   captures every 5 s until two captures agree (the data has all streamed in and is drawn),
   and writes the page as ``DIR/<tab>.png``.

Needs ``chromium`` on the PATH (``apt-get install chromium``) and the ``rerun`` command of
rerun-sdk. Prints one line per tab.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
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
from collections.abc import Iterator
from pathlib import Path

import websocket

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from firmware_py.monitor.rerun_sink import TABS

SETTLE_EVERY_S = 5.0
CHROMIUM_FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--use-angle=swiftshader",  # software WebGL: no GPU here
    "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist",
    "--hide-scrollbars",
)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def rerun_command() -> str:
    here = Path(sys.executable).with_name("rerun")
    return str(here) if here.exists() else (shutil.which("rerun") or "rerun")


def make_rrd(log: Path, rrd: Path, tab: str, at: float | None) -> None:
    command = [sys.executable, "-m", "firmware_py.cli", "viz", str(log), "--save", str(rrd)]
    command += ["--tab", tab] + (["--until", f"{at:g}"] if at is not None else [])
    subprocess.run(command, check=True, capture_output=True, text=True, timeout=600)


@contextlib.contextmanager
def web_viewer(rrd: Path) -> Iterator[str]:
    """Rerun's web viewer serving ``rrd``; yields the page's URL."""
    http, grpc = free_port(), free_port()
    server = subprocess.Popen(
        [
            rerun_command(),
            "--serve-web",
            str(rrd),
            "--web-viewer-port",
            str(http),
            "--port",
            str(grpc),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "RERUN_ANALYTICS": "0"},
        start_new_session=True,  # the ``rerun`` script runs the viewer binary as a child
    )
    try:
        url = f"http://127.0.0.1:{http}/"
        for _ in range(100):
            with contextlib.suppress(OSError):
                urllib.request.urlopen(url, timeout=1).close()
                break
            time.sleep(0.1)
        relay = urllib.parse.quote(f"rerun+http://127.0.0.1:{grpc}/relay", safe="")
        yield f"{url}?url={relay}"
    finally:
        _stop(server)


def _stop(proc: subprocess.Popen) -> None:
    """End a process and every process it started (its session's group)."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)


class DevTools:
    """A headless Chromium page driven over the DevTools protocol."""

    def __init__(self, width: int, height: int) -> None:
        self.size = (width, height)
        browser = chromium()
        if browser is None:
            raise RuntimeError("chromium is not installed (apt-get install chromium)")
        self.port = free_port()
        self.profile = tempfile.TemporaryDirectory(
            prefix="exo-chromium-", ignore_cleanup_errors=True
        )
        self.proc = subprocess.Popen(
            [
                browser,
                *CHROMIUM_FLAGS,
                f"--window-size={width},{height}",
                f"--remote-debugging-port={self.port}",
                f"--user-data-dir={self.profile.name}",
                "about:blank",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,  # chromium's renderer and GPU processes with it
        )
        self.ws = websocket.create_connection(self._page_socket(), timeout=60)
        self._id = 0

    def _page_socket(self) -> str:
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            with contextlib.suppress(OSError, ValueError, StopIteration):
                listing = urllib.request.urlopen(f"http://127.0.0.1:{self.port}/json", timeout=1)
                page = next(t for t in json.load(listing) if t["type"] == "page")
                return page["webSocketDebuggerUrl"]
            time.sleep(0.2)
        raise RuntimeError("chromium's DevTools did not come up within 30 s")

    def call(self, method: str, **params) -> dict:
        self._id += 1
        self.ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:
            answer = json.loads(self.ws.recv())
            if answer.get("id") == self._id:
                if "error" in answer:
                    raise RuntimeError(f"{method}: {answer['error']}")
                return answer.get("result", {})

    def screenshot(self, url: str, wait_s: float, out: Path, settle_max_s: float) -> float:
        """Open ``url``, wait ``wait_s``, then capture every ``SETTLE_EVERY_S`` until two
        captures in a row are the same (the viewer has drawn all it received: on the software
        rasterizer an 8-cycle recording streams into the web viewer for 30-60 s) or
        ``settle_max_s`` has passed; writes the last. Returns the seconds it took."""
        self.call("Page.enable")
        width, height = self.size  # the page's own viewport, not the window's less its frame
        self.call(
            "Emulation.setDeviceMetricsOverride",
            width=width,
            height=height,
            deviceScaleFactor=1,
            mobile=False,
        )
        started = time.monotonic()
        self.call("Page.navigate", url=url)
        time.sleep(wait_s)
        # the panels only: the top bar's latency counter and the time panel tick on their own
        panels = {"x": 0, "y": 60, "width": width, "height": height - 120, "scale": 1}
        previous = None
        while time.monotonic() - started < settle_max_s:
            data = self.call("Page.captureScreenshot", format="png", clip=panels)["data"]
            if data == previous:
                break
            previous = data
            time.sleep(SETTLE_EVERY_S)
        data = self.call("Page.captureScreenshot", format="png")["data"]
        out.write_bytes(base64.b64decode(data))
        return time.monotonic() - started

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.ws.close()
        _stop(self.proc)
        self.profile.cleanup()


def screenshots(
    log: Path,
    out: Path,
    at: float | None,
    wait_s: float,
    size: tuple[int, int],
    settle_max_s: float = 180.0,
    tabs: tuple[str, ...] = TABS,
) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    written = []
    with tempfile.TemporaryDirectory(prefix="exo-shots-") as tmp:
        for tab in tabs:
            rrd = Path(tmp) / f"{tab.replace(' ', '_')}.rrd"
            make_rrd(log, rrd, tab, at)
            page = DevTools(*size)
            try:
                with web_viewer(rrd) as url:
                    png = out / f"{tab.replace(' ', '_')}.png"
                    took = page.screenshot(url, wait_s, png, settle_max_s)
            finally:
                page.close()
            written.append(png)
            kib = png.stat().st_size // 1024
            print(f"{tab}: {png} ({kib} KiB, drawn in {took:.0f} s)", flush=True)
    return written


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("log", type=Path, help="a run's bus.log (candump)")
    parser.add_argument("--out", type=Path, required=True, help="the folder for the PNGs")
    parser.add_argument("--at", type=float, help="bus time to show, s (default: the end)")
    parser.add_argument("--wait", type=float, default=20.0, help="seconds before the first capture")
    parser.add_argument(
        "--settle-max", type=float, default=180.0, help="the most seconds for the view to settle"
    )
    parser.add_argument("--size", default="1600x1300", help="the page, WxH pixels")
    parser.add_argument(
        "--tab", action="append", choices=TABS, help="only this tab (repeatable; default: all)"
    )
    args = parser.parse_args()
    if not args.log.exists():
        parser.error(f"{args.log}: no such file")
    try:
        width, height = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        parser.error(f"--size {args.size}: WxH, e.g. 1600x1000")
    if chromium() is None:
        parser.error("chromium is not installed (apt-get install chromium)")
    tabs = tuple(args.tab) if args.tab else TABS
    screenshots(args.log, args.out, args.at, args.wait, (width, height), args.settle_max, tabs)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``tools/rrd_screenshots.py``: every tab of the Rerun view in Rerun's web viewer, rendered by
headless Chromium with software WebGL, one PNG per tab. Chromium is installed from Debian's
packages where the machine allows it; elsewhere the test is skipped with the reason."""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from jobs.run import RunOptions, run_job

REPO = Path(__file__).resolve().parents[1]
TOOL = REPO / "tools" / "rrd_screenshots.py"


def _chromium_ready() -> str | None:
    """None when Chromium can run, else why not (after trying to install it)."""
    if importlib.util.find_spec("websocket") is None:
        return "websocket-client is not installed (pip install -e '.[dev]')"
    if shutil.which("chromium") or shutil.which("chromium-browser"):
        return None
    if shutil.which("apt-get") is None or os.geteuid() != 0:
        return "chromium is not installed, and Debian's apt-get is not available to install it"
    try:
        done = subprocess.run(
            ["apt-get", "install", "-y", "-q", "chromium"],
            capture_output=True,
            text=True,
            timeout=900,
            env={**os.environ, "DEBIAN_FRONTEND": "noninteractive"},
        )
    except subprocess.TimeoutExpired:
        return "installing chromium took longer than 15 minutes"
    if done.returncode != 0 or shutil.which("chromium") is None:
        return f"installing chromium failed: {done.stderr.strip()[-300:]}"
    return None


def test_every_tab_is_rendered_by_a_real_browser(tmp_path):
    reason = _chromium_ready()
    if reason:
        pytest.skip(reason)
    run = tmp_path / "run"
    run_job(RunOptions(gait_cycles=3, out_dir=run, can="virtual:shots"))
    shots = tmp_path / "shots"
    command = [sys.executable, str(TOOL), str(run / "bus.log"), "--out", str(shots)]
    # a short settling: the panels drawn is what is checked (the README's pictures settle fully)
    command += ["--at", "4.5", "--size", "1200x900", "--wait", "10", "--settle-max", "30"]
    done = subprocess.run(command, capture_output=True, text=True, timeout=900, cwd=REPO)
    assert done.returncode == 0, done.stderr[-2000:]
    for name in ("left_leg", "right_leg", "bus"):
        image = mpimg.imread(shots / f"{name}.png")
        assert image.shape[:2] == (900, 1200), name
        # the viewer drew its panels: not the loading splash (a logo on a plain page)
        colours = np.unique((image[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)
        assert len(colours) > 200, (name, len(colours))

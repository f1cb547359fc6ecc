"""The controller killed mid-run (SIGKILL, no chance to clean up): the bus log, which the HIL
serving the hub writes, is complete; the drives stop on their own (their consumer of the
controller's heartbeat, 300 ms, then 0x6007: disable voltage); the rig, run on alone by the
HIL, records it."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time

import numpy as np

from firmware_py.canbus import plan

CANDUMP_LINE = re.compile(r"^\(\d+\.\d{6}\) can0 [0-9A-F]{3}#([0-9A-F]{2})* R$")
CONSUMER_S = 3 * plan.HEARTBEAT_MS / 1000.0


def test_drives_stop_on_their_own_when_the_controller_is_killed(tmp_path):
    exo = [sys.executable, "-m", "firmware_py.cli"]
    serve = ["--can", "serve:127.0.0.1:0", "--bus-log", str(tmp_path / "bus.log")]
    hil = subprocess.Popen(
        [*exo, "hil", *serve, "--out", str(tmp_path), "--gait-cycles", "40"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        join = hil.stdout.readline().strip().rpartition(" on ")[2]
        ctrl = subprocess.Popen(
            [*exo, "controller", "--can", join, "--duration", "50", "--config", "emulated_rig"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        time.sleep(6.0)  # boot, calibration and walking: well into the run
        ctrl.send_signal(signal.SIGKILL)
        ctrl.wait(timeout=10)
        assert hil.wait(timeout=60) == 0
    finally:
        if hil.poll() is None:
            hil.kill()
    lines = (tmp_path / "bus.log").read_text().splitlines()
    assert all(CANDUMP_LINE.match(line) for line in lines), "a torn line in the bus log"
    syncs = [line for line in lines if " 080#" in line]
    last_sync = float(syncs[-1][1:9])
    assert last_sync > 6.0, "killed before walking: the test needs a slower kill"
    truth = np.load(tmp_path / "hil.npz")
    t = truth["t"]
    assert t[-1] >= last_sync + 0.9  # the rig ran on alone for its second
    unpowered = (truth["left_powered"] < 0.5) & (truth["right_powered"] < 0.5)
    stopped = t[np.flatnonzero(unpowered & (t > last_sync))[0]]
    assert stopped - last_sync <= CONSUMER_S + 0.02  # the drives' own consumers
    assert np.all(unpowered[t >= stopped])  # and they stay stopped

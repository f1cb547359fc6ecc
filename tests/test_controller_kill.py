"""The controller's end, however it comes. Killed mid-run (SIGKILL, no chance to clean up): the
bus log, which the HIL serving the hub writes, is complete; the drives stop on their own
(their consumer of the controller's heartbeat, 10 ms, then 0x6007: disable voltage); the rig,
run on alone by the HIL, records it. Terminated (SIGTERM) or broken by an exception: the
drives to the safe state first, then its own log written."""

from __future__ import annotations

import json
import pathlib
import re
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from firmware_py.canbus import plan
from firmware_py.params import SupervisorParams

CANDUMP_LINE = re.compile(r"^\(\d+\.\d{6}\) can0 [0-9A-F]{3}#([0-9A-F]{2})* R$")
CONSUMER_S = plan.heartbeat_consumer_ms(plan.CONTROLLER) / 1000.0
CONTROLLER = ["controller", "--duration", "50", "--config", "emulated_rig"]


SIGNAL_AT_S = 6.5  # simulated: boot, calibration and walking, well into the run


def _wait_until_simulated(log: pathlib.Path, t_s: float, hil, timeout_s: float = 120.0) -> None:
    """Until the lock-step bus log has reached ``t_s`` of simulated time (its lines carry the
    SYNC's time): a wall-clock wait would depend on how fast this machine is today."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert hil.poll() is None, "the HIL ended before the signal"
        if log.exists():
            with log.open("rb") as f:
                f.seek(max(0, log.stat().st_size - 4096))
                lines = f.read().split(b"\n")[:-1]  # the last may be half written
            if lines and lines[-1].startswith(b"(") and float(lines[-1][1:].split(b")")[0]) >= t_s:
                return
        time.sleep(0.05)
    raise AssertionError(f"the run did not reach {t_s} s of simulated time in {timeout_s} s")


def _signal_mid_run(tmp_path, signum: int, controller_args: tuple[str, ...] = ()) -> int:
    """The HIL serving the hub (its bus log and truth in ``tmp_path``), the controller joined
    to it, and ``signum`` sent to the controller once the run is ``SIGNAL_AT_S`` in (boot,
    calibration and walking: well into the run). Returns the controller's exit status, once
    the HIL has ended on its own."""
    exo = [sys.executable, "-m", "firmware_py.cli"]
    serve = ["--can", "serve:127.0.0.1:0", "--bus-log", str(tmp_path / "bus.log")]
    hil = subprocess.Popen(
        [*exo, "hil", *serve, "--out", str(tmp_path), "--gait-cycles", "40"],
        stdout=subprocess.PIPE,
        text=True,
    )
    ctrl = None
    try:
        join = hil.stdout.readline().strip().rpartition(" on ")[2]
        ctrl = subprocess.Popen(
            [*exo, *CONTROLLER, "--can", join, *controller_args],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        _wait_until_simulated(tmp_path / "bus.log", SIGNAL_AT_S, hil)
        ctrl.send_signal(signum)
        status = ctrl.wait(timeout=30)
        assert hil.wait(timeout=60) == 0
        return status
    finally:
        for proc in (hil, ctrl):
            if proc is not None and proc.poll() is None:
                proc.kill()


def test_drives_stop_on_their_own_when_the_controller_is_killed(tmp_path):
    _signal_mid_run(tmp_path, signal.SIGKILL)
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


def test_sigterm_stops_the_drives_first_and_the_log_is_written(tmp_path):
    """SIGTERM (or SIGINT) to the controller: a trip at the next cycle, the safe-state SYNCs
    (a pulling cable paid out first, 50 ms at most, then the drives disabled), NMT Stopped,
    and its own log written as at any end."""
    out = tmp_path / "controller"
    # a fault's status: it did not finish its run
    assert _signal_mid_run(tmp_path, signal.SIGTERM, ("--out", str(out))) == 1
    result = json.loads((out / "controller.json").read_text())
    assert result["fault"] == "stopped by SIGTERM"
    ctrl_log = np.load(out / "controller.npz")
    truth = np.load(tmp_path / "hil.npz")
    stopped_at = ctrl_log["t"][np.argmax(ctrl_log["left_fault"])]
    assert stopped_at > 6.0
    t = truth["t"]
    release_s = SupervisorParams().fault_release_max_s
    after = t > stopped_at + release_s + 0.005  # the disable applies at the next SYNCs
    for side in ("left", "right"):
        assert np.all(truth[f"{side}_powered"][after] < 0.5)
    assert t[-1] - stopped_at <= 0.5  # the controller ended within 0.5 s of the stop


def test_an_exception_in_the_loop_disables_the_drives_and_keeps_the_record():
    from jobs.engine import run_engine
    from jobs.options import RunOptions, controller_params
    from jobs.run import make_rig

    opts = RunOptions(gait_cycles=6)
    rig = make_rig(opts)

    def broken_after_8_s(master_step):
        def step(self, t, feedback):
            if t > 8.0:
                raise RuntimeError("a bug in the control law")
            return master_step(self, t, feedback)

        return step

    from firmware_py.core.exo import ExoController

    original = ExoController.step
    ExoController.step = broken_after_8_s(original)
    try:
        run = run_engine(rig, controller_params(opts), rig.end_s)
    finally:
        ExoController.step = original
    assert "a bug in the control law" in run.result.fault
    assert len(run.master.trace.rows) > 7000  # the record up to the failure is kept
    truth = run.nodes.truth.arrays(rig)
    last = truth["t"] > truth["t"][-1] - 0.0005
    for side in ("left", "right"):
        assert np.all(truth[f"{side}_powered"][last] < 0.5)


def test_a_full_disk_loses_no_record(tmp_path):
    """The record is written after the drives are safe; a file the disk refuses (a
    ``/dev/full`` behind its name: every write fails with ENOSPC) is reported by name and
    error and written whole elsewhere, the partial one removed, the others where asked."""
    from firmware_py.master.app import write_outputs
    from jobs.engine import run_engine
    from jobs.options import RunOptions, controller_params
    from jobs.run import make_rig

    full = pathlib.Path("/dev/full")
    if not full.exists():
        pytest.skip("no /dev/full on this system to stand for a full disk")
    opts = RunOptions(gait_cycles=0, stand_s=1.0)
    rig = make_rig(opts)
    run = run_engine(rig, controller_params(opts), rig.end_s)
    assert run.master is not None
    out = tmp_path / "out"
    out.mkdir()
    (out / "controller.npz").symlink_to(full)
    problems = write_outputs(out, run.master, run.result)
    assert len(problems) == 1 and "controller.npz" in problems[0], problems
    assert "No space left on device" in problems[0]
    moved = pathlib.Path(problems[0].split("written to ")[1].split(" instead")[0])
    assert moved.exists() and not (out / "controller.npz").exists()
    kept = np.load(moved)
    assert np.array_equal(kept["t"], run.master.trace.arrays()["t"])
    assert (out / "strides.json").exists() and (out / "controller.json").exists()
    shutil.rmtree(moved.parent)

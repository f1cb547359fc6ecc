"""The controller and the HIL as separate processes on real SocketCAN (vcan0), inside the small
VM of ``../shared/tools/vcanvm``: this machine's kernel has no SocketCAN of its own."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hil.gait_data import shared_gait_dir

VCANVM = shared_gait_dir().parent / "tools" / "vcanvm"
VCANVM_HOME = Path(os.environ.get("VCANVM_HOME", Path.home() / ".cache" / "vcanvm"))


def _vcanvm_ready() -> str | None:
    """None when the VM can run, else the reason it cannot."""
    if not (VCANVM / "run").exists():
        return f"the vcanvm tool is not at {VCANVM} (../shared is absent)"
    if not (VCANVM_HOME / "initramfs.cpio.gz").exists():
        if shutil.which("apt-get") is None:
            return "vcanvm needs Debian's apt-get for its setup"
        try:
            setup = subprocess.run(
                ["bash", str(VCANVM / "setup")], capture_output=True, text=True, timeout=900
            )
        except subprocess.TimeoutExpired:
            return "vcanvm setup took longer than 15 minutes"
        if setup.returncode != 0:
            return f"vcanvm setup failed: {setup.stderr.strip()[-300:]}"
    if shutil.which("qemu-system-x86_64") is None:
        return "qemu-system-x86_64 is not installed"
    return None


def _in_vm(script: str, out: Path, timeout_s: int) -> None:
    """Run a shell script inside vcanvm; what it writes under ``out`` comes back."""
    env = {**os.environ, "VCANVM_OUT": str(out), "VCANVM_TIMEOUT": str(timeout_s)}
    vm = subprocess.run(
        ["bash", str(VCANVM / "run"), script],
        capture_output=True,
        text=True,
        timeout=timeout_s + 100,
        env=env,
    )
    assert vm.returncode == 0, vm.stderr[-2000:]


def test_controller_and_hil_on_vcan0_carry_the_in_memory_bus(tmp_path, gait_cycles):
    """``exo run`` on real SocketCAN: the HIL and the controller as processes on vcan0, a
    recorder on the bus; the same seed's log equals the in-memory engine's, byte for byte.
    Then ``exo controller --dry-run`` against ``exo hil`` on vcan0 passes, ``tools/deploy/
    can-up.sh`` brings vcan1 up, and ``canplayer`` replays the run's log onto it into the
    Rerun listener, every frame decoded."""
    reason = _vcanvm_ready()
    if reason:
        pytest.skip(reason)
    out = tmp_path / "vm"
    out.mkdir()
    options = ["--gait-cycles", "1", "--stand", "1.5", "--seed", "7"]
    exo = f"{sys.executable} -m firmware_py.cli"
    repo = Path(__file__).resolve().parents[1]
    # then the dry run (issue 13) against the HIL on the same real bus, as a lab checks its
    # network before a walk: it ends the HIL with its NMT Stopped
    script = (
        f"cd {repo} && {exo} run --can socketcan:vcan0 {' '.join(options)} --out {out}/run"
        f" > {out}/run.txt 2>&1; echo $? > {out}/rc;"
        f" ({exo} hil --can socketcan:vcan0 --gait-cycles 1 > {out}/hil.txt 2>&1 &);"
        f" sleep 3; {exo} controller --can socketcan:vcan0 --dry-run > {out}/dry.txt 2>&1;"
        f" echo $? > {out}/dry_rc;"
        # and the deployment steps: the interface brought up by the project's script, the
        # run's log replayed onto it with can-utils' canplayer into the Rerun listener
        # (its first 200 frames and the NMT Stop, 10 ms apart: the listener on the VM's
        # emulated CPU took 588 of 2000 sent 2 ms apart, the socket's buffer overrun)
        f" tools/deploy/can-up.sh vcan1 > {out}/can_up.txt 2>&1; echo $? > {out}/can_up_rc;"
        f" {{ head -n 200 {out}/run/bus.log; grep ' 000#0200 ' {out}/run/bus.log; }}"
        f" > {out}/replay.log;"
        f" (timeout 300 {exo} viz --live --can socketcan:vcan1 --lockstep --exit-on-stop"
        f" --save {out}/replay.rrd > {out}/viz.txt 2>&1; echo $? > {out}/viz_rc) &"
        f" for i in $(seq 1 200); do grep -q listening {out}/viz.txt && break; sleep 1; done;"
        f" canplayer -g 10 -I {out}/replay.log vcan1=can0; wait"
    )
    _in_vm(script, out, timeout_s=900)
    report = (out / "run.txt").read_text()
    assert (out / "rc").read_text().strip() == "0", report
    assert "socketcan:vcan0 (separate processes)" in report
    result = json.loads((out / "run" / "controller.json").read_text())
    assert result["fault"] is None
    assert {b["name"] for b in result["boot"]} == {
        "drive_left",
        "drive_right",
        "imu_left",
        "imu_right",
        "loadcell",
    }
    here = tmp_path / "memory"
    command = [sys.executable, "-m", "firmware_py.cli", "run", "--can", "virtual", *options]
    local = subprocess.run(
        [*command, "--out", str(here)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert local.returncode == 0, local.stderr[-2000:]
    assert (out / "run" / "bus.log").read_bytes() == (here / "bus.log").read_bytes()
    dry = (out / "dry.txt").read_text()
    assert (out / "dry_rc").read_text().strip() == "0", dry
    assert "dry run passed" in dry and dry.count("| ok |") == 5, dry
    can_up = (out / "can_up.txt").read_text()
    assert (out / "can_up_rc").read_text().strip() == "0", can_up
    assert "qlen 1000" in can_up and "UP" in can_up, can_up
    viz = (out / "viz.txt").read_text()
    assert (out / "viz_rc").read_text().strip() == "0", viz
    logged = len((out / "replay.log").read_text().splitlines())
    assert f"{logged} frames" in viz and "0 unknown, 0 malformed" in viz, (logged, viz)
    assert (out / "replay.rrd").stat().st_size > 0


def test_deployment_checks_on_vcan0(tmp_path):
    """Issue 13 on real SocketCAN: the dry run names a node of another product than its DCF
    and a DCF value the drive refuses; a real-time session on the kernel's SYNC (SocketCAN's
    broadcast manager) counts every SYNC the kernel sent and ends in the safe state; the two
    SYNC clocks measured. The VM's CPU is emulated, ~30x slower than this machine: the HIL
    cannot answer in 1 ms there, so late feedback is what the session meets."""
    reason = _vcanvm_ready()
    if reason:
        pytest.skip(reason)
    import re

    from firmware_py.master.configuration import DCF_DIR

    files = tmp_path / "lab"
    files.mkdir()
    other = (DCF_DIR / "drive_left.dcf").read_text()
    other = other.replace("ProductNumber=0x00030923", "ProductNumber=0x00030924")
    (files / "left_other_product.dcf").write_text(other)
    refused = re.sub(
        r"(\[605A\][^\[]*?ParameterValue=)0", r"\g<1>9", (DCF_DIR / "drive_right.dcf").read_text()
    )
    (files / "right_refused.dcf").write_text(refused)
    (files / "lab.toml").write_text(
        '[nodes.drive_left]\ndcf = "left_other_product.dcf"\n\n'
        '[nodes.drive_right]\ndcf = "right_refused.dcf"\n'
    )
    out = tmp_path / "vm"
    out.mkdir()
    exo = f"{sys.executable} -m firmware_py.cli"
    repo = Path(__file__).resolve().parents[1]
    script = (
        f"cd {repo} && ({exo} hil --can socketcan:vcan0 --gait-cycles 1 > {out}/hil1.txt 2>&1 &);"
        f" sleep 3; {exo} controller --can socketcan:vcan0 --dry-run --config {files}/lab.toml"
        f" > {out}/dry.txt 2>&1; echo $? > {out}/dry_rc; sleep 1;"
        f" ({exo} hil --can socketcan:vcan0 --realtime --gait-cycles 1 > {out}/hil2.txt 2>&1 &);"
        f" sleep 3; {exo} controller --can socketcan:vcan0 --realtime --sync kernel"
        f" --duration 3 --out {out}/rt > {out}/rt.txt 2>&1; echo $? > {out}/rt_rc; sleep 1;"
        f" {sys.executable} tools/sync_timing.py --can socketcan:vcan0 --seconds 1"
        f" --json {out}/sync.json > {out}/sync.txt 2>&1; echo $? > {out}/sync_rc"
    )
    _in_vm(script, out, timeout_s=600)
    dry = (out / "dry.txt").read_text()
    assert (out / "dry_rc").read_text().strip() == "1", dry
    assert (
        "drive_left: drive_left (node 10) is vendor 0x0000009A product 0x00030923; its DCF "
        "expects vendor 0x0000009A product 0x00030924" in dry
    ), dry
    assert "drive_right: drive_right (node 11) refused 0x605A:0 = 9 of its DCF" in dry, dry
    assert dry.count("| ok |") == 3 and "dry run FAILED" in dry, dry
    # the session on the kernel's SYNC
    console = (out / "rt.txt").read_text()
    assert "SYNC: sent by the kernel's broadcast manager" in console, console
    for line in ("SCHED_FIFO", "mlockall", "receive buffer", "timing: SYNC (kernel)"):
        assert line in console, console
    result = json.loads((out / "rt" / "controller.json").read_text())
    timing = result["timing"]
    assert timing["sync_source"] == "kernel", timing
    log = (out / "rt" / "controller_bus.log").read_text().splitlines()
    syncs = sum(" 080#" in line for line in log)
    # every SYNC the kernel sent during the loop is a cycle, run or passed: the master's count
    # is the bus's, whatever Python's own timing in the emulated CPU
    assert abs(syncs - round(result["simulated_s"] * 1000)) <= 2, (syncs, result["simulated_s"])
    # late feedback: computed on the previous SYNC's TPDOs, and where it stays away a trip
    # by name; either way the drives end disabled and the network stopped
    assert timing["stale_feedback_cycles"] > 0, timing
    assert result["fault"] is None or re.search(
        r"heartbeat lost|missing for \d+ SYNC periods|EMCY 0x8130", result["fault"]
    ), result["fault"]
    assert any(" 30A#0000" in line for line in log) and any(" 30B#0000" in line for line in log)
    assert any(" 000#0200" in line for line in log)
    sync = json.loads((out / "sync.json").read_text())
    assert (out / "sync_rc").read_text().strip() == "0", (out / "sync.txt").read_text()
    assert sync["python"]["frames"] > 0 and sync["kernel"]["frames"] > 0, sync

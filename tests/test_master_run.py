"""The controller's master on the bus: a lock-step run, its faults and its safe state."""

import struct

import numpy as np
import pytest

from firmware_py.canbus import plan
from firmware_py.canbus.cia402 import State
from firmware_py.canbus.memory_bus import MemoryBus
from firmware_py.core.exo import ExoController
from firmware_py.core.supervisor import Mode
from firmware_py.master import runtime
from firmware_py.master.app import boot_network
from firmware_py.master.runtime import SAFE_STATE_MAX_S, ControllerMaster
from hil.gait_data import shared_gait_dir
from tests.bus_support import KernelTimedMemoryBus, hil_on_memory_bus, new_channel, standing_rig

VENDOR_DCF = shared_gait_dir().parent / "eds" / "elmo_gold.dcf"


def _master(channel):
    bus = MemoryBus(channel)
    boot_network(bus, log=lambda _: None)
    return ControllerMaster(bus, ExoController(), plan.DriveScaling()), bus


def _run(master, until=None, hook=None):
    def stop(m):
        if hook is not None:
            hook(m)
        return until is not None and m.t >= until

    master.run(stop, max_seconds=(until or 30.0) + 10.0)


def test_lock_step_run_walks_and_shuts_down():
    channel = new_channel()
    rig = standing_rig(strides=8)
    with hil_on_memory_bus(channel, rig) as nodes:
        master, bus = _master(channel)
        try:
            _run(master, until=rig.end_s)
        finally:
            bus.shutdown()
        assert master.fault_reason is None
        assert master.exo.done
        assert all(leg.mode is Mode.DONE for leg in master.exo.legs.values())
        # both legs walked through start-up into assistance
        trace = master.trace.arrays()
        assert trace["left_assisting"].any() and trace["right_assisting"].any()
        assert max(trace["left_force"]) > 0.8 * master.exo.params.amplitude_n
        # the controller read what the load-cell node sent, to the 0.1 N of the wire format,
        # less the zero it measured with the cable slack
        sent = nodes.truth.column("left_load_cell") - master.zeroing.tare["left"]
        n = min(len(sent), len(trace["left_force"]))
        half = n // 2  # after the standing calibration, when the zero is applied
        assert np.max(np.abs(trace["left_force"][half:n] - sent[half:n])) <= 0.051
        assert abs(master.zeroing.tare["left"] - 1.5) < 0.2  # the amplifier's zero offset
        # and the drives were disabled at the end: the cables went slack
        for drive in nodes.drives.values():
            assert drive.state is State.SWITCH_ON_DISABLED


def test_drive_fault_trips_both_legs():
    channel = new_channel()
    with hil_on_memory_bus(channel) as nodes:
        master, bus = _master(channel)

        def inject(m):
            if m.sync_count == 1500:
                nodes.drives["right"].inject_fault()

        try:
            _run(master, until=4.0, hook=inject)
        finally:
            bus.shutdown()
        assert master.fault_reason is not None
        assert "drive_right (node 11) EMCY 0x2310" in master.fault_reason
        assert all(leg.mode is Mode.FAULT for leg in master.exo.legs.values())
        assert nodes.drives["left"].state is State.SWITCH_ON_DISABLED  # disable voltage
        # ended after the safe-state SYNCs that follow a fault (0.45 s: issue 12's 0.5 s)
        assert master.t <= 1.5 + SAFE_STATE_MAX_S + 0.002


def test_heartbeat_loss_names_the_node():
    channel = new_channel()
    with hil_on_memory_bus(channel) as nodes:
        master, bus = _master(channel)

        def silence(m):
            if m.sync_count == 1000:
                nodes.imus["left"].node.nmt.stop_heartbeat()

        try:
            _run(master, until=4.0, hook=silence)
        finally:
            bus.shutdown()
        assert master.fault_reason is not None
        assert master.fault_reason.startswith("imu_left (node 20) heartbeat lost")


def test_missing_pdo_beyond_its_deadline(monkeypatch):
    monkeypatch.setattr(runtime, "LOCKSTEP_DEADLINE_S", 0.3)
    channel = new_channel()
    with hil_on_memory_bus(channel) as nodes:
        master, bus = _master(channel)

        def unplug(m):
            if m.sync_count == 500:
                # its TPDO made invalid, as an SDO write would: it stops sending
                nodes.loadcell.node.set_data(0x1800, 1, struct.pack("<I", 0x80000000 | 0x19E))

        try:
            _run(master, until=3.0, hook=unplug)
        finally:
            bus.shutdown()
        assert master.fault_reason is not None
        assert "no LOADCELL from loadcell for SYNC 501" in master.fault_reason


def test_master_with_drives_on_the_vendor_dictionary():
    if not VENDOR_DCF.exists():
        pytest.skip(f"Elmo's dictionary not found at {VENDOR_DCF} (../shared is absent)")
    channel = new_channel()
    with hil_on_memory_bus(channel, drive_od=VENDOR_DCF) as nodes:
        master, bus = _master(channel)
        try:
            _run(master, until=3.0)
        finally:
            bus.shutdown()
        assert master.fault_reason is None
        assert (
            nodes.drives["left"].node.object_dictionary.device_information.product_name
            == "Gold Drive"
        )
        trace = master.trace.arrays()
        assert trace["left_retraction"].max() > 10.0  # the pretension moved the cable


def test_real_time_run_reads_its_feedback():
    """SYNC on the wall clock: the cycle computes on this SYNC's TPDOs when they come in time,
    on the latest ones otherwise, and never on a missing frame (pretension needs the force)."""
    channel = new_channel()
    with hil_on_memory_bus(channel, standing_rig(strides=2)):
        bus = MemoryBus(channel)
        boot_network(bus, log=lambda _: None)
        master = ControllerMaster(bus, ExoController(), plan.DriveScaling(), realtime=True)
        modes = {}

        def watch(m):
            if m.t >= 3.9 and not modes:
                modes.update({side: leg.mode for side, leg in m.exo.legs.items()})

        try:
            _run(master, until=4.0, hook=watch)
        finally:
            bus.shutdown()
    assert master.fault_reason is None and master.exo.fault is None
    timing = master.timing.summary()
    assert timing["cycles"] >= 3900 and "stale_feedback_cycles" in timing
    # pretension found its 20 N and both legs went on: the force reached the controller
    assert set(modes.values()) <= {Mode.RELEASE, Mode.SILENT}, modes
    trace = master.trace.arrays()
    assert max(trace["left_force"]) >= master.exo.params.supervisor.pretension_force_n
    assert np.count_nonzero(trace["left_force"][1000:]) > 0.9 * len(trace["left_force"][1000:])


def test_real_time_run_on_a_kernel_timed_sync():
    """``--sync kernel``: the master sends no SYNC of its own; each cycle starts when the
    timer's SYNC comes in, a SYNC that came while the master was busy is counted (the bus's
    count, which the nodes keep, stays the master's), and the run controls as on its own
    clock."""
    channel = new_channel()
    with hil_on_memory_bus(channel, standing_rig(strides=2)) as nodes:
        bus = KernelTimedMemoryBus(channel, slowdown=5.0)
        boot_network(bus, log=lambda _: None)
        master = ControllerMaster(
            bus, ExoController(), plan.DriveScaling(), realtime=True, sync="kernel"
        )
        try:
            _run(master, until=2.0)
        finally:
            bus.shutdown()
        assert master.fault_reason is None and master.exo.fault is None
        assert master.sync_count == nodes.sync_count == bus.timer_frames  # one count
    timing = master.timing.summary()
    assert timing["sync_source"] == "kernel" and timing["cycles"] >= 1900
    assert timing["worst_cycle"]["total_us"] > 0.0
    trace = master.trace.arrays()
    assert np.count_nonzero(trace["left_force"]) > 0.9 * len(trace["left_force"])  # fed

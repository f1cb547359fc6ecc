"""``exo controller --dry-run`` against the emulated nodes on the in-memory bus: the network
checked as a run would boot it, the drives never enabled, one line naming each mismatch."""

from __future__ import annotations

import dataclasses
import re

import canopen
import pytest

from firmware_py.canbus import plan
from firmware_py.canbus.cia402 import State
from firmware_py.canbus.memory_bus import MemoryBus
from firmware_py.master import configuration
from firmware_py.master.dry_run import dry_run, format_table
from hil.nodes.drive import DriveEmulator
from tests.bus_support import hil_on_memory_bus, new_channel


def _dry_run(prepare=None, dcf_files=None):
    """The dry run's checks, and every drive state the emulators went through."""
    channel = new_channel()
    states: list[State] = []

    step = DriveEmulator.device_step

    def recorded(drive: DriveEmulator, t: float) -> None:
        states.append(drive.state)
        step(drive, t)

    with pytest.MonkeyPatch.context() as patch, hil_on_memory_bus(channel, prepare=prepare):
        # the class's: a node's attributes are slots, no instance takes a method of its own
        patch.setattr(DriveEmulator, "device_step", recorded)
        # as `exo controller` opens it: a bus the master reads in its own thread
        bus = MemoryBus(channel)
        try:
            checks = dry_run(canopen.Network(bus), log=lambda line: None, dcf_files=dcf_files)
        finally:
            bus.shutdown()
    return checks, states


def test_the_emulated_network_passes_and_no_drive_is_enabled():
    checks, states = _dry_run()
    table = format_table(checks)
    assert all(c.ok for c in checks), table
    assert [c.name for c in checks] == [n.name for n in plan.SLAVES]
    for c in checks:
        assert c.configuration.endswith(".dcf written, read back"), table
        assert c.errors == "none", table
        assert c.heartbeat == f"{plan.heartbeat_ms(plan.NODE_BY_NAME[c.name])} ms", table
    assert states and State.OPERATION_ENABLED not in states  # SYNC ran; no motor powered
    assert "dry run passed" in table


def test_a_node_of_another_make_fails_with_its_line():
    def wrong_product(nodes):
        drive = nodes.drives["left"]
        drive.spec = dataclasses.replace(drive.spec, product_code=0x00012345)

    checks, states = _dry_run(wrong_product)
    by_name = {c.name: c for c in checks}
    assert not by_name["drive_left"].ok and by_name["drive_right"].ok
    assert "product 0x00012345" in by_name["drive_left"].problems[0]
    assert State.OPERATION_ENABLED not in states
    assert "dry run FAILED" in format_table(checks)


def test_a_value_the_node_does_not_keep_fails_with_both_values():
    """A drive that accepts 0x6007 but keeps its own value (a firmware that clips it)."""

    def ignores_abort_option(nodes):
        drive = nodes.drives["right"]
        set_data = drive.node.set_data

        def keep_own(index, subindex, data, check_writable=False):
            set_data(index, subindex, data, check_writable)
            if index == 0x6007:  # the write is answered, and the drive's own 1 stays
                drive._store(0x6007, 0, (1).to_bytes(2, "little"))

        drive.node.set_data = keep_own

    checks, _ = _dry_run(ignores_abort_option)
    right = {c.name: c for c in checks}["drive_right"]
    assert not right.ok
    assert "0x6007:0 written 3, read back 1" in right.problems[0], right.problems


def test_a_dcf_value_the_node_refuses_fails_with_its_line(tmp_path):
    """A lab's DCF asks for a quick-stop option CiA 402 does not define: the drive refuses
    the write, and the dry run names the object, the value and the abort."""
    ours = configuration.dcf_path(plan.drive("left")).read_text()
    theirs = re.sub(r"(\[605A\][^\[]*?ParameterValue=)0", r"\g<1>9", ours)
    assert theirs != ours
    (tmp_path / "drive_left.dcf").write_text(theirs)
    checks, states = _dry_run(dcf_files={"drive_left": tmp_path / "drive_left.dcf"})
    by_name = {c.name: c for c in checks}
    assert by_name["drive_right"].ok and not by_name["drive_left"].ok
    (line,) = by_name["drive_left"].problems
    assert "refused 0x605A:0 = 9 of its DCF" in line and "0x06090030" in line, line
    assert State.OPERATION_ENABLED not in states


def test_a_dcf_that_is_not_the_plan_is_refused_before_the_bus(tmp_path):
    """A DCF whose TPDO another COB-ID than the plan decodes: refused by name, before a frame."""
    ours = configuration.dcf_path(plan.node("loadcell")).read_text()
    (tmp_path / "loadcell.dcf").write_text(
        ours.replace("ParameterValue=$NODEID+0x180", "ParameterValue=$NODEID+0x280")
    )
    with pytest.raises(
        configuration.ConfigurationError,
        match=r"loadcell: loadcell.dcf differs from the bus plan: "
        r"TPDO 1 \(0x1800\) COB-ID 0x29E, the plan's LOADCELL 0x19E",
    ):
        _dry_run(dcf_files={"loadcell": tmp_path / "loadcell.dcf"})


def test_a_silent_tpdo_is_named():
    def mute_load_cell(nodes):
        nodes.loadcell.go_bus_off()

    checks, _ = _dry_run(mute_load_cell)
    cell = {c.name: c for c in checks}["loadcell"]
    assert not cell.ok and cell.problems

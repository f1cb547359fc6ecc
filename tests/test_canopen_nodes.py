"""CANopen behaviour of the node emulators, driven by the real master's boot sequence."""

import dataclasses
import itertools
import struct

import can
import canopen
import pytest
from canopen.objectdictionary import ObjectDictionary
from canopen.sdo.exceptions import SdoAbortedError

from firmware_py.canbus import cia402, plan
from firmware_py.canbus.cia402 import Command, State
from firmware_py.master.boot import BootError, NetworkBoot
from hil.nodes.drive import DriveEmulator
from tests.bus_support import client_network, collecting, hil_on_memory_bus, new_channel


def _sync(bus, n=1, nodes=None, master_heartbeat=True):
    """Send ``n`` SYNCs (the emulators process each as it is sent), with the controller's
    heartbeat on its period as the master sends it (the drives consume it)."""
    start = None if nodes is None else nodes.sync_count
    period = plan.heartbeat_ms(plan.CONTROLLER)
    beat = can.Message(arbitration_id=0x701, data=b"\x05", is_extended_id=False)
    for i in range(n):
        bus.send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))
        if master_heartbeat and i % period == 0:
            bus.send(beat)
    assert nodes is None or nodes.sync_count == start + n


@pytest.fixture
def booted():
    channel = new_channel()
    with hil_on_memory_bus(channel) as nodes, client_network(channel) as (network, bus):
        boot = NetworkBoot(network)
        boot.run()
        assert all(n.nmt_state == 5 for n in nodes.nodes)  # NMT start came with its frame
        yield nodes, channel, bus, boot


def test_boot_brings_every_node_up(booted):
    nodes, _channel, _bus, boot = booted
    for drive in nodes.drives.values():
        assert drive.state is State.OPERATION_ENABLED
        assert drive.mode == 3
    for n in nodes.nodes:
        assert n.nmt_state == 5  # operational
    # the PDO configuration written by SDO is what the drive now holds
    sdo = boot.remote["drive_right"].sdo
    assert struct.unpack("<I", sdo.upload(0x1400, 1))[0] == 0x181  # shared command RPDO
    assert sdo.upload(0x1600, 0)[0] == 5
    assert struct.unpack("<I", sdo.upload(0x1600, 5))[0] == 0x60FF0020
    assert struct.unpack("<I", sdo.upload(0x1600, 1))[0] == 0x00050008  # UNSIGNED8 dummy
    assert struct.unpack("<I", sdo.upload(0x1801, 1))[0] & 0x80000000  # unused TPDO2 off
    assert struct.unpack("<H", sdo.upload(0x1017, 0))[0] == plan.FAST_HEARTBEAT_MS


def test_identity_mismatch_names_the_node():
    channel = new_channel()

    def wrong_product(nodes):
        drive = nodes.drives["left"]
        drive.spec = dataclasses.replace(drive.spec, product_code=0x00012345)

    expected = r"drive_left \(node 10\) is vendor 0x0000009A product 0x00012345"
    with (
        hil_on_memory_bus(channel, prepare=wrong_product),
        client_network(channel) as (net, _),
        pytest.raises(BootError, match=expected),
    ):
        NetworkBoot(net).run()


def test_identity_checks_the_major_revision():
    """CiA 301 0x1018:3: a node of another major revision (another CANopen behaviour) stops
    the boot by name; another minor revision (a fix) is accepted and logged."""

    def revision(value):
        def prepare(nodes):
            drive = nodes.drives["right"]
            drive.spec = dataclasses.replace(drive.spec, revision=value)

        return prepare

    planned = plan.NODE_BY_NAME["drive_right"].revision
    channel = new_channel()
    expected = r"drive_right \(node 11\) is revision 0x000203F6; its DCF expects major"
    with (
        hil_on_memory_bus(channel, prepare=revision(0x000203F6)),
        client_network(channel) as (net, _),
        pytest.raises(BootError, match=expected),
    ):
        NetworkBoot(net).run()
    lines: list[str] = []
    channel = new_channel()
    with (
        hil_on_memory_bus(channel, prepare=revision(planned + 1)),
        client_network(channel) as (net, _),
    ):
        NetworkBoot(net, log=lines.append).run()
    assert any("drive_right" in line and "minor only" in line for line in lines), lines


def test_missing_node_names_the_node():
    channel = new_channel()

    def unplug_load_cell(nodes):
        nodes.nodes.remove(nodes.loadcell)

    with (
        hil_on_memory_bus(channel, prepare=unplug_load_cell),
        client_network(channel) as (net, _),
        pytest.raises(BootError, match=r"no boot-up .* from loadcell \(node 30\)"),
    ):
        NetworkBoot(net).reset_and_wait(timeout=0.5)


def test_sdo_abort_codes():
    channel = new_channel()
    with hil_on_memory_bus(channel), client_network(channel) as (network, _):
        node = canopen.RemoteNode(10, ObjectDictionary())
        network.add_node(node)
        cases = [
            (lambda: node.sdo.upload(0x2FFF, 0), 0x06020000),  # object does not exist
            (lambda: node.sdo.upload(0x1018, 9), 0x06090011),  # sub-index does not exist
            (lambda: node.sdo.download(0x6040, 0, b"\x06\x00\x00\x00"), 0x06070010),  # size
            (lambda: node.sdo.download(0x6041, 0, b"\x00\x00"), 0x06010002),  # read only
        ]
        for call, code in cases:
            with pytest.raises(SdoAbortedError) as exc:
                call()
            assert exc.value.code == code


def test_heartbeat_period_counts_in_sync_time(booted):
    nodes, channel, bus, _boot = booted
    with collecting(channel) as collector:
        for _ in range(10):
            _sync(bus, 100, nodes)  # 1 s of simulated time in 100-SYNC steps
    syncs, beats = 0, []
    for m in collector.frames:
        if m.arbitration_id == 0x080:
            syncs += 1
        elif m.arbitration_id == 0x70A:
            beats.append(syncs)
    period = plan.heartbeat_ms(plan.node("drive_left"))  # one SYNC per ms
    assert len(beats) == 1000 // period
    assert {b - a for a, b in itertools.pairwise(beats)} == {period}
    assert all(m.data == b"\x05" for m in collector.with_id(0x70A))


def test_fault_sends_emcy_with_history_and_resets_on_rising_edge(booted):
    nodes, channel, bus, boot = booted
    drive = nodes.drives["left"]
    with collecting(channel) as collector:
        drive.inject_fault()
        _sync(bus, 5, nodes)
    emcy = collector.with_id(0x08A)
    assert len(emcy) == 1 and len(emcy[0].data) == 8
    code, register = struct.unpack_from("<HB", emcy[0].data)
    assert code == 0x2310 and register & 0x01 and register & 0x02
    sdo = boot.remote["drive_left"].sdo
    assert sdo.upload(0x1003, 0)[0] == 1
    assert struct.unpack("<I", sdo.upload(0x1003, 1))[0] == 0x2310
    assert struct.unpack("<H", sdo.upload(0x603F, 0))[0] == 0x2310
    assert boot.drive_state(plan.drive("left")) is State.FAULT
    sdo.download(0x6040, 0, struct.pack("<H", Command.FAULT_RESET))
    assert boot.drive_state(plan.drive("left")) is State.SWITCH_ON_DISABLED
    assert sdo.upload(0x1001, 0)[0] == 0


def test_state_machine_walk_and_quick_stop(booted):
    nodes, _channel, bus, boot = booted
    n = plan.drive("right")
    sdo = boot.remote[n.name].sdo

    def command(word, expected):
        sdo.download(0x6040, 0, struct.pack("<H", word))
        assert boot.drive_state(n) is expected

    command(Command.DISABLE_OPERATION, State.SWITCHED_ON)
    command(Command.SHUTDOWN, State.READY_TO_SWITCH_ON)
    command(Command.DISABLE_VOLTAGE, State.SWITCH_ON_DISABLED)
    command(Command.SHUTDOWN, State.READY_TO_SWITCH_ON)
    command(Command.SWITCH_ON, State.SWITCHED_ON)
    command(Command.ENABLE_OPERATION, State.OPERATION_ENABLED)
    # the DCF's quick-stop option 0: the drive function disabled at once, no ramp
    assert struct.unpack("<h", sdo.upload(0x605A, 0))[0] == 0
    command(Command.QUICK_STOP, State.SWITCH_ON_DISABLED)
    # Elmo's default, 2: the quick-stop ramp first, then Switch on disabled once at rest
    sdo.download(0x605A, 0, struct.pack("<h", 2))
    command(Command.SHUTDOWN, State.READY_TO_SWITCH_ON)
    command(Command.SWITCH_ON, State.SWITCHED_ON)
    command(Command.ENABLE_OPERATION, State.OPERATION_ENABLED)
    command(Command.QUICK_STOP, State.QUICK_STOP_ACTIVE)
    _sync(bus, 3, nodes)  # at rest: the stop completes and option code 2 disables the drive
    assert boot.drive_state(n) is State.SWITCH_ON_DISABLED


@pytest.mark.parametrize(
    ("option", "reaction"),
    [(3, State.SWITCH_ON_DISABLED), (2, State.SWITCH_ON_DISABLED), (1, State.FAULT)],
)
def test_drive_reacts_as_0x6007_says_when_the_master_heartbeat_stops(booted, option, reaction):
    """0x6007 = 3 (the DCF's: quick stop, with 0x605A = 0 the motor free at once), 2 (disable
    voltage) or 1 (Elmo's default: a fault, 0x603F = 0x8130); the EMCY 0x8130 either way."""
    nodes, channel, bus, boot = booted
    drive = nodes.drives["left"]
    sdo = boot.remote["drive_left"].sdo
    assert struct.unpack("<h", sdo.upload(0x6007, 0))[0] == 3  # what the boot wrote
    sdo.download(0x6007, 0, struct.pack("<h", option))
    assert drive.state is State.OPERATION_ENABLED
    with collecting(channel) as seen:
        _sync(bus, 400, nodes, master_heartbeat=False)  # no controller heartbeat (consumer: 10 ms)
    assert drive.state is reaction
    assert 1 in drive.heartbeat_lost
    (emcy,) = seen.with_id(0x08A)
    assert struct.unpack_from("<H", emcy.data)[0] == 0x8130
    if option == 1:
        assert struct.unpack("<H", sdo.upload(0x603F, 0))[0] == 0x8130
    register = sdo.upload(0x1001, 0)[0]  # CiA 301: the generic bit with any error
    assert register & 0x01 and register & 0x10  # generic, communication


def test_rpdo_applies_on_the_next_sync(booted):
    nodes, _channel, bus, _boot = booted
    from firmware_py.canbus.codec import CODECS

    bus.send(
        can.Message(
            arbitration_id=0x181,
            data=CODECS["DRIVE_CMD"].pack_raw(1000, -2000),
            is_extended_id=False,
        )
    )
    left, right = nodes.drives["left"], nodes.drives["right"]
    assert struct.unpack("<i", left.raw(0x60FF, 0))[0] == 0  # not before the SYNC
    _sync(bus, 1, nodes)
    assert struct.unpack("<i", left.raw(0x60FF, 0))[0] == 1000
    assert struct.unpack("<i", right.raw(0x60FF, 0))[0] == -2000


def test_short_rpdo_is_an_emcy(booted):
    nodes, channel, bus, _boot = booted
    with collecting(channel) as collector:
        bus.send(can.Message(arbitration_id=0x181, data=b"\x01\x02", is_extended_id=False))
        _sync(bus, 1, nodes)
    codes = {struct.unpack_from("<H", m.data)[0] for m in collector.with_id(0x08A)}
    assert codes == {0x8210}


def test_a_failed_boot_leaves_no_drive_enabled(monkeypatch):
    """drive_right ends every controlword in Fault: the boot fails on it, after drive_left was
    enabled, and drive_left is disabled again before the error is raised."""
    channel = new_channel()

    written = DriveEmulator.on_object_written

    def fault_again(drive: DriveEmulator, index: int, subindex: int, data: bytes) -> None:
        written(drive, index, subindex, data)
        if drive.spec.side == "right" and index == 0x6040:
            drive.inject_fault()

    monkeypatch.setattr(DriveEmulator, "on_object_written", fault_again)
    with (
        hil_on_memory_bus(channel) as nodes,
        client_network(channel) as (network, _),
    ):
        boot = NetworkBoot(network, log=lambda line: None)
        with pytest.raises(BootError, match="drive_right"):
            boot.run()
        assert nodes.drives["left"].state is State.SWITCH_ON_DISABLED
        assert not any(d.state is State.OPERATION_ENABLED for d in nodes.drives.values())


def test_heartbeat_consumer_starts_with_the_first_heartbeat():
    """CiA 301: a consumer monitors from the first heartbeat it receives. Configured but never
    fed, the drive does not fault; fed once and then starved, it faults after its 300 ms."""
    channel = new_channel()
    with hil_on_memory_bus(channel) as nodes, client_network(channel) as (network, bus):
        drive = nodes.drives["left"]
        sdo = network.add_node(canopen.RemoteNode(drive.node.id, ObjectDictionary())).sdo
        sdo.download(0x1016, 1, struct.pack("<I", (0x01 << 16) | 300))
        _sync(bus, 1000, nodes, master_heartbeat=False)  # a second with no heartbeat of node 1
        assert not drive.heartbeat_lost and drive.state is not State.FAULT
        bus.send(can.Message(arbitration_id=0x701, data=b"\x05", is_extended_id=False))
        _sync(bus, 300, nodes, master_heartbeat=False)
        assert not drive.heartbeat_lost  # 300 ms since: not yet more than the consumer time
        _sync(bus, 2, nodes, master_heartbeat=False)
        assert drive.heartbeat_lost == {1}


def test_statusword_velocity_bits_in_profile_velocity_mode(booted):
    """CiA 402 pv mode: bit 12 (speed zero) and bit 10 (target reached) once the actual
    velocity has stayed within the threshold / window for their times (Elmo's defaults: 100
    counts/s for 20 ms); moving away from zero clears bit 12."""
    from firmware_py.canbus.codec import CODECS

    nodes, _channel, bus, _boot = booted
    left = nodes.drives["left"]

    def command(counts_s: int) -> None:
        data = CODECS["DRIVE_CMD"].pack_raw(counts_s, 0)
        bus.send(can.Message(arbitration_id=0x181, data=data, is_extended_id=False))

    command(0)
    _sync(bus, 25, nodes)  # standing: zero speed, zero target, for more than 20 ms
    assert left.statusword & (1 << 12) and left.statusword & (1 << 10)
    assert cia402.decode_statusword(left.statusword) is State.OPERATION_ENABLED
    command(-20_000)  # paying out: the slack cable lets the motor turn freely
    _sync(bus, 30, nodes)
    assert not left.statusword & (1 << 12)
    assert abs(struct.unpack("<i", left.raw(0x606C, 0))[0]) > 100


def test_target_velocity_is_held_to_the_max_profile_velocity(booted):
    """CiA 402 0x607F bounds the velocity a drive follows in profile velocity mode, whatever
    0x60FF asks: the DCF's limit guards against a master gone wrong."""
    nodes, _channel, bus, boot = booted
    drive, sdo = nodes.drives["left"], boot.remote["drive_left"].sdo
    sdo.download(0x607F, 0, struct.pack("<I", 100_000))
    for asked, followed in ((400_000, 100_000), (-400_000, -100_000), (50_000, 50_000)):
        sdo.download(0x60FF, 0, struct.pack("<i", asked))
        _sync(bus, 2, nodes)
        assert drive._target_velocity() == followed


def test_each_kind_of_node_runs_the_inherited_methods_as_its_own_code_and_keeps_overrides():
    """``EmulatedNode.__init_subclass__``: a kind of node gets its own copy of each method it
    inherits from the base (the same bytecode, caches of its own), never one that replaces
    a method its own class or a parent defines."""
    from hil.nodes.base import EmulatedNode
    from hil.nodes.sensors import ImuNode, LoadCellNode

    kinds = (DriveEmulator, ImuNode, LoadCellNode)
    shared = EmulatedNode.on_sync
    # distinct code objects (equal ones compare equal: count them by identity)
    assert len({id(kind.on_sync.__code__) for kind in kinds} | {id(shared.__code__)}) == 4
    for kind in kinds:
        assert kind.on_sync.__code__.co_code == shared.__code__.co_code
        assert kind.on_sync.__qualname__ == shared.__qualname__  # tracebacks read the same

    class Tuned(DriveEmulator):
        def advance(self, t: float) -> None:
            super().advance(t)

    assert Tuned.device_step is DriveEmulator.device_step  # the parent's override, kept
    assert Tuned.on_sync is DriveEmulator.on_sync  # the parent's copy: no copy of a copy
    assert Tuned.advance is Tuned.__dict__["advance"]  # its own method, untouched

"""No frame on the bus, however wrong, takes an emulated node down (issue 12's fuzz test).

A seeded generator throws thousands of frames at the whole node set (both drives, both IMU
nodes' worth of sensors, the load cells): any 11-bit identifier, DLC 0-8, any payload, any
order, any NMT state on the way (the NMT commands are fuzzed too). The in-memory bus records
every exception a listener raises, so the node set must have raised none; then every node must
still boot on an NMT reset, answer SDO, and produce its heartbeat.
"""

from __future__ import annotations

import random
import struct

import can
import pytest

from firmware_py.canbus import plan
from firmware_py.canbus.memory_bus import MemoryBus
from hil.gait_data import shared_gait_dir
from tests.bus_support import client_network, collecting, hil_on_memory_bus, new_channel

FRAMES = 6000
VENDOR_DCF = shared_gait_dir().parent / "eds" / "elmo_gold.dcf"


def _interesting_ids(nodes) -> list[int]:
    """The identifiers the nodes react to: NMT, SYNC, their SDO servers, their RPDOs, the
    heartbeats they consume."""
    ids = [plan.NMT_COB_ID, plan.SYNC_COB_ID]
    for n in nodes.nodes:
        ids += [0x600 + n.node.id, 0x700 + n.node.id, 0x200 + n.node.id, 0x300 + n.node.id]
    return [*ids, 0x181, 0x77F, 0x7FF]


def _fuzz_frames(rng: random.Random, interesting: list[int], count: int):
    for _ in range(count):
        cob = rng.choice(interesting) if rng.random() < 0.6 else rng.randrange(0x800)
        dlc = 8 if 0x600 < cob < 0x680 and rng.random() < 0.5 else rng.randrange(9)
        data = bytes(rng.randrange(256) for _ in range(dlc))
        yield can.Message(arbitration_id=cob, data=data, is_extended_id=False)


@pytest.mark.parametrize(("seed", "dictionary"), [(0, "project"), (1, "project"), (2, "vendor")])
def test_thousands_of_random_frames_leave_every_node_answering(seed, dictionary):
    """The drives from the project's EDS, and from Elmo's own DCF."""
    drive_od = None
    if dictionary == "vendor":
        if not VENDOR_DCF.is_file():
            pytest.skip(f"Elmo's dictionary not found at {VENDOR_DCF} (../shared is absent)")
        drive_od = VENDOR_DCF
    channel = new_channel()
    rng = random.Random(seed)
    with hil_on_memory_bus(channel, drive_od=drive_od) as nodes:
        fuzzer = MemoryBus(channel)
        for frame in _fuzz_frames(rng, _interesting_ids(nodes), FRAMES):
            fuzzer.send(frame)
        assert not fuzzer.failures and not nodes.bus.failures, nodes.bus.failures[:1]
        # recovery as a master would do it: reset every node, then talk to each
        fuzzer.send(can.Message(arbitration_id=0, data=b"\x81\x00", is_extended_id=False))
        with client_network(channel) as (network, bus), collecting(channel) as seen:
            for n in nodes.nodes:
                remote = network.add_node(n.node.id, n.node.object_dictionary)
                vendor = struct.unpack("<I", remote.sdo.upload(0x1018, 1))[0]
                assert vendor == n.spec.vendor_id, n.name
                remote.sdo.download(0x1017, 0, struct.pack("<H", 50))
            for _ in range(120):  # 120 ms of SYNCs: two heartbeats of 50 ms at least
                bus.send(can.Message(arbitration_id=plan.SYNC_COB_ID, data=b""))
            for n in nodes.nodes:
                beats = seen.with_id(0x700 + n.node.id)
                assert len(beats) >= 2, n.name
                assert bytes(beats[-1].data) == b"\x7f", n.name  # pre-operational
        fuzzer.shutdown()


def _sdo(nodes, channel, node_id: int, request: bytes) -> list[bytes]:
    """The server's answers to one raw request."""
    with collecting(channel) as seen:
        sender = MemoryBus(channel)
        sender.send(can.Message(arbitration_id=0x600 + node_id, data=request))
        sender.shutdown()
    return [bytes(m.data) for m in seen.with_id(0x580 + node_id)]


def test_sdo_server_answers_bad_requests_as_cia_301_says():
    channel = new_channel()
    with hil_on_memory_bus(channel) as nodes:
        node_id = nodes.drives["left"].node.id
        assert _sdo(nodes, channel, node_id, b"") == []  # DLC 0: no request, ignored
        assert _sdo(nodes, channel, node_id, b"\x40\x18\x10") == []  # short: ignored
        # an unknown command specifier as the first request: aborted 0x05040001, naming the
        # request's own object
        (answer,) = _sdo(nodes, channel, node_id, b"\xe0\x40\x60\x00\x00\x00\x00\x00")
        assert answer == struct.pack("<BHBL", 0x80, 0x6040, 0, 0x05040001)
        # a segment with no transfer in progress
        (answer,) = _sdo(nodes, channel, node_id, b"\x60" + bytes(7))
        assert struct.unpack("<BHBL", answer)[3] == 0x05040001
        # NMT Stopped: SDO is not served (CiA 301); NMT start brings it back
        sender = MemoryBus(channel)
        sender.send(can.Message(arbitration_id=0, data=bytes([0x02, node_id])))
        assert _sdo(nodes, channel, node_id, b"\x40\x18\x10\x01" + bytes(4)) == []
        sender.send(can.Message(arbitration_id=0, data=bytes([0x80, node_id])))
        (answer,) = _sdo(nodes, channel, node_id, b"\x40\x18\x10\x01" + bytes(4))
        assert answer[0] == 0x43  # expedited upload response, four bytes
        # an NMT frame of the wrong length is not an NMT command
        sender.send(can.Message(arbitration_id=0, data=b"\x02"))
        sender.shutdown()
        assert nodes.drives["left"].nmt_state == 127

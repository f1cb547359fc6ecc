"""SDO downloads a node refuses, with CiA 301's abort codes: values outside the dictionary's
limits or the device's own, the error history, and PDO mappings written out of CiA 301's
sequence or beyond what a frame carries."""

from __future__ import annotations

import struct

import canopen
import pytest
from canopen.objectdictionary import ObjectDictionary
from canopen.sdo.exceptions import SdoAbortedError

from hil.gait_data import shared_gait_dir
from tests.bus_support import client_network, hil_on_memory_bus, new_channel

VENDOR_DCF = shared_gait_dir().parent / "eds" / "elmo_gold.dcf"
DRIVE = 10  # drive_left


def _refused(call) -> int:
    with pytest.raises(SdoAbortedError) as exc:
        call()
    return exc.value.code


@pytest.fixture
def drive_sdo():
    channel = new_channel()
    with hil_on_memory_bus(channel), client_network(channel) as (network, _):
        node = canopen.RemoteNode(DRIVE, ObjectDictionary())
        network.add_node(node)
        yield node.sdo


def u32(value: int) -> bytes:
    return struct.pack("<I", value)


def test_values_the_drive_does_not_take(drive_sdo):
    assert _refused(lambda: drive_sdo.download(0x6060, 0, b"\x63")) == 0x06090030  # mode 99
    drive_sdo.download(0x6060, 0, b"\x03")  # profile velocity: taken
    assert drive_sdo.upload(0x6061, 0) == b"\x03"
    assert _refused(lambda: drive_sdo.download(0x605A, 0, b"\x09\x00")) == 0x06090030
    assert _refused(lambda: drive_sdo.download(0x1003, 0, b"\x05")) == 0x06090030
    drive_sdo.download(0x1003, 0, b"\x00")  # 0 clears the history: taken


def test_pdo_mapping_follows_cia_301s_sequence(drive_sdo):
    # RPDO 1 is valid by default: its mapping cannot change
    assert not struct.unpack("<I", drive_sdo.upload(0x1400, 1))[0] & 0x80000000
    assert _refused(lambda: drive_sdo.download(0x1600, 1, u32(0x60400010))) == 0x08000022
    cob = struct.unpack("<I", drive_sdo.upload(0x1400, 1))[0]
    drive_sdo.download(0x1400, 1, u32(cob | 0x80000000))  # invalidate
    drive_sdo.download(0x1600, 1, u32(0x60400010))  # sub 0 is 0: an entry may change
    drive_sdo.download(0x1600, 0, b"\x01")  # one entry mapped: entries are fixed again
    assert _refused(lambda: drive_sdo.download(0x1600, 1, u32(0x60FF0020))) == 0x08000022
    drive_sdo.download(0x1600, 0, b"\x00")  # clear the count: entries may change now
    assert _refused(lambda: drive_sdo.download(0x1600, 1, u32(0x2FFF0010))) == 0x06020000
    assert _refused(lambda: drive_sdo.download(0x1600, 1, u32(0x60410010))) == 0x06040041
    assert _refused(lambda: drive_sdo.download(0x1600, 1, u32(0x60400008))) == 0x06040041
    for sub, entry in ((1, 0x60FF0020), (2, 0x60FF0020), (3, 0x60FF0020)):
        drive_sdo.download(0x1600, sub, u32(entry))
    assert _refused(lambda: drive_sdo.download(0x1600, 0, b"\x03")) == 0x06040042  # 96 bits
    drive_sdo.download(0x1600, 0, b"\x02")  # 64 bits: one frame
    drive_sdo.download(0x1400, 1, u32(cob))  # valid again


def test_limits_of_the_vendors_own_dictionary():
    if not VENDOR_DCF.is_file():
        pytest.skip(f"Elmo's dictionary not found at {VENDOR_DCF} (../shared is absent)")
    channel = new_channel()
    with (
        hil_on_memory_bus(channel, drive_od=VENDOR_DCF),
        client_network(channel) as (network, _),
    ):
        sdo = network.add_node(canopen.RemoteNode(DRIVE, ObjectDictionary())).sdo
        # Elmo's DCF: abort connection option code 0-3, halt option code 1-2
        assert _refused(lambda: sdo.download(0x6007, 0, b"\x04\x00")) == 0x06090031
        assert _refused(lambda: sdo.download(0x605D, 0, b"\x00\x00")) == 0x06090032
        sdo.download(0x6007, 0, b"\x01\x00")
        # the DCF limits 0x1016:1 to 65535; CiA 301 puts the producer's node ID in bits
        # 16-23, and a master's consumer entry is taken
        sdo.download(0x1016, 1, u32((0x01 << 16) | 250))

"""What an SDO download may write, as CiA 301 and the node's EDS/DCF say; a refused write
raises ``SdoAbortedError`` with the abort code CiA 301 assigns (the SDO server sends it).

canopen's ``LocalNode`` checks only that the object exists and is writable. Here, in order:

* the data's length against the object's size (0x06070010, "data type does not match,
  length of service parameter does not match");
* the value against the dictionary's LowLimit / HighLimit (0x06090032 / 0x06090031), for the
  application's objects (0x2000 on). The communication objects (0x1000-0x1FFF) keep to CiA
  301's own definitions, which a vendor file's limits can contradict: Elmo's DCF gives the
  heartbeat consumer 0x1016:1 a HighLimit of 65535, which would refuse the node-ID field
  (bits 16-23) CiA 301 puts in it, and so every master's consumer entry;
* 0x1003:0 (the error history) takes only 0, which clears it (0x06090030 otherwise);
* PDO mappings (0x1600-0x17FF, 0x1A00-0x1BFF), CiA 301's sequence: while the PDO is valid
  (COB-ID bit 31 clear) nothing of its mapping may change, and an entry only while sub 0 is 0
  (0x08000022); an entry names an object that exists (0x06020000), may be mapped (EDS
  ``PDOMapping``), is writable for an RPDO or readable for a TPDO, with its own bit length
  (0x06040041); sub 0 counts only entries that fit one frame, 64 bits (0x06040042).

Dummy entries (indices 0x0001-0x0007, the standard data types) map padding and are allowed.
"""

from __future__ import annotations

from canopen.objectdictionary import ObjectDictionary
from canopen.objectdictionary.datatypes import NUMBER_TYPES
from canopen.sdo.exceptions import SdoAbortedError

from firmware_py.canbus.od import variable

LENGTH_MISMATCH = 0x06070010
VALUE_TOO_HIGH = 0x06090031
VALUE_TOO_LOW = 0x06090032
VALUE_RANGE = 0x06090030
NOT_IN_OD = 0x06020000
CANNOT_MAP = 0x06040041
PDO_TOO_LONG = 0x06040042
DEVICE_STATE = 0x08000022
DUMMY_INDICES = frozenset(range(0x0001, 0x0008))  # the standard data types: mapped padding
APPLICATION_OBJECTS = 0x2000  # manufacturer and device profile areas: the file's limits apply
PDO_BITS = 64


def check_download(od: ObjectDictionary, stored, index: int, subindex: int, data: bytes) -> None:
    """Refuse ``data`` for ``index:subindex`` where CiA 301 or the dictionary does.
    ``stored(index, subindex) -> bytes`` reads the node's current values."""
    obj = variable(od, index, subindex)
    if obj is None:
        return  # canopen answers a missing object itself (0x06020000 / 0x06090011)
    if obj.fixed_size and obj.data_type in NUMBER_TYPES:
        if len(data) != len(obj) // 8:
            raise SdoAbortedError(LENGTH_MISMATCH)
        value = obj.decode_raw(data)
        if index >= APPLICATION_OBJECTS:
            if obj.max is not None and value > obj.max:
                raise SdoAbortedError(VALUE_TOO_HIGH)
            if obj.min is not None and value < obj.min:
                raise SdoAbortedError(VALUE_TOO_LOW)
        if index == 0x1003 and subindex == 0 and value != 0:
            raise SdoAbortedError(VALUE_RANGE)
    if 0x1600 <= index <= 0x17FF or 0x1A00 <= index <= 0x1BFF:
        _check_mapping(od, stored, index, subindex, data)


def _u32(raw: bytes) -> int:
    return int.from_bytes(raw[:4].ljust(4, b"\0"), "little")


def _check_mapping(od: ObjectDictionary, stored, index: int, subindex: int, data: bytes) -> None:
    communication = index - 0x200
    try:
        valid = not _u32(stored(communication, 1)) & 0x80000000
    except (KeyError, SdoAbortedError):
        valid = False
    if valid:
        raise SdoAbortedError(DEVICE_STATE)
    receive = index < 0x1A00
    if subindex == 0:
        count = data[0] if data else 0
        bits = 0
        for s in range(1, count + 1):
            try:
                bits += _u32(stored(index, s)) & 0xFF
            except (KeyError, SdoAbortedError):
                raise SdoAbortedError(CANNOT_MAP) from None
        if bits > PDO_BITS:
            raise SdoAbortedError(PDO_TOO_LONG)
        return
    try:
        count = stored(index, 0)[:1]
    except (KeyError, SdoAbortedError):
        count = b""  # no value yet (a vendor DCF's unconfigured PDO): nothing is mapped
    if count not in (b"", b"\0"):
        raise SdoAbortedError(DEVICE_STATE)  # entries change only while sub 0 is 0
    entry = _u32(data)
    mapped_index, mapped_sub, bits = entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF
    if mapped_index in DUMMY_INDICES:
        return
    target = variable(od, mapped_index, mapped_sub)
    if target is None:
        raise SdoAbortedError(NOT_IN_OD)
    accessible = target.writable if receive else target.readable
    if not (target.pdo_mappable and accessible) or len(target) != bits:
        raise SdoAbortedError(CANNOT_MAP)

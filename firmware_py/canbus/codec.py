"""Pack and unpack PDO payloads by the bus plan: one precompiled ``struct`` per PDO.

The hot path of both the master and the emulators goes through here, so layouts are compiled
once (``canopen``'s PDO maps decode through per-variable objects, which costs several times
more per frame at 1 kHz and per node).
"""

from __future__ import annotations

import struct

from firmware_py.canbus import plan

_STRUCT_CODES = {"i8": "b", "u8": "B", "i16": "h", "u16": "H", "i32": "i", "u32": "I"}
_RANGES = {
    "i8": (-128, 127),
    "u8": (0, 255),
    "i16": (-32768, 32767),
    "u16": (0, 65535),
    "i32": (-(2**31), 2**31 - 1),
    "u32": (0, 2**32 - 1),
}


class PdoCodec:
    def __init__(self, pdo: plan.Pdo) -> None:
        self.pdo = pdo
        self.struct = struct.Struct("<" + "".join(_STRUCT_CODES[f.dtype] for f in pdo.fields))
        self.scales = tuple(f.scale for f in pdo.fields)
        self.signals = tuple(f.signal for f in pdo.fields)
        self._ranges = tuple(_RANGES[f.dtype] for f in pdo.fields)
        self.unpack_raw = self.struct.unpack_from  # (data) -> raw integers
        self.pack_raw = self.struct.pack  # (*raw) -> bytes

    def unpack(self, data: bytes | bytearray) -> tuple[float, ...]:
        """Physical values (raw times scale)."""
        raw = self.struct.unpack_from(data)
        return tuple([r * s for r, s in zip(raw, self.scales, strict=True)])

    def pack(self, *values: float) -> bytes:
        """From physical values, rounded and saturated to each field's integer range."""
        raw = []
        for v, s, (lo, hi) in zip(values, self.scales, self._ranges, strict=True):
            r = round(v / s)
            raw.append(lo if r < lo else hi if r > hi else r)
        return self.struct.pack(*raw)


CODECS = {p.name: PdoCodec(p) for p in plan.PDOS}

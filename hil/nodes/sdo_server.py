"""canopen's SDO server, made safe against any frame on the bus.

**Where canopen falls short** (canopen 2.x ``SdoServer``): it unpacks the command byte before
its error handling, so an SDO request with DLC 0 raises ``struct.error`` out of the network's
dispatch; its ``abort`` packs the index of the current transfer, which is ``None`` until the
first initiate, so an unknown command specifier (or a stray segment) as a node's first request
raises again inside the abort; and a later abort names the *previous* transfer's object.
It also serves SDO in every NMT state, where CiA 301 stops SDO in Stopped.

This server answers as CiA 301 prescribes:

* a request that is not eight bytes long (CiA 301 fixes the SDO frame at DLC 8) carries no
  complete request: ignored, and counted in ``ignored``;
* in NMT Stopped only NMT (and the heartbeat) run: SDO requests are ignored;
* an abort names the request's own multiplexer (bytes 1-3);
* a segment request with no transfer in progress, and an unknown command specifier, are
  aborted with 0x05040001 ("command specifier not valid or unknown").
"""

from __future__ import annotations

import struct
from collections.abc import Callable

from canopen.sdo.constants import (
    ABORT_INVALID_COMMAND_SPECIFIER,
    REQUEST_ABORTED,
    REQUEST_BLOCK_DOWNLOAD,
    REQUEST_BLOCK_UPLOAD,
    REQUEST_DOWNLOAD,
    REQUEST_SEGMENT_DOWNLOAD,
    REQUEST_SEGMENT_UPLOAD,
    REQUEST_UPLOAD,
    RESPONSE_ABORTED,
)
from canopen.sdo.server import SDO_STRUCT, SdoServer

from hil.nodes.download_check import variable

#: a node's check of a download before it is written (``hil.nodes.download_check``)
DownloadCheck = Callable[[int, int, bytes], None]
EXPEDITED = 0x02
SIZE_SPECIFIED = 0x01
TOGGLE_BIT = 0x10
SDO_FRAME_BYTES = 8
NMT_STOPPED = 4
_INITIATE = (REQUEST_UPLOAD, REQUEST_DOWNLOAD, REQUEST_BLOCK_UPLOAD, REQUEST_BLOCK_DOWNLOAD)
_KNOWN = (*_INITIATE, REQUEST_SEGMENT_UPLOAD, REQUEST_SEGMENT_DOWNLOAD, REQUEST_ABORTED)


_SEGMENT_OF = {REQUEST_SEGMENT_UPLOAD: REQUEST_UPLOAD, REQUEST_SEGMENT_DOWNLOAD: REQUEST_DOWNLOAD}
NO_MORE_DATA = 0x01


class RobustSdoServer(SdoServer):
    """An SDO server no request can crash; see the module's docstring."""

    def __init__(self, rx_cobid: int, tx_cobid: int, node) -> None:
        super().__init__(rx_cobid, tx_cobid, node)
        self.ignored = 0
        self._segmented: int | None = None  # the initiate (upload, download) in progress
        self.check_download: DownloadCheck = lambda index, subindex, data: None
        self.bus_off = False  # an injected fault: the node takes no frame

    def on_request(self, can_id: int, data: bytes, timestamp: float) -> None:
        if len(data) != SDO_FRAME_BYTES or self._node.nmt._state == NMT_STOPPED or self.bus_off:
            self.ignored += 1
            return
        command, index, subindex = struct.unpack_from("<BHB", data)
        ccs = command & 0xE0
        if ccs not in _KNOWN:
            self._abort_request(index, subindex, ABORT_INVALID_COMMAND_SPECIFIER)
            return
        if ccs in _SEGMENT_OF and _SEGMENT_OF[ccs] != self._segmented:
            # a segment of no transfer (or of the other direction's): index and subindex are
            # not in a segment request, so the abort names the transfer's or 0:0
            self.abort(ABORT_INVALID_COMMAND_SPECIFIER)
            return
        if ccs in _INITIATE:
            self._index, self._subindex = index, subindex
            self._buffer, self._segmented = None, None
        super().on_request(can_id, data, timestamp)
        self._follow(ccs, command)

    def _follow(self, ccs: int, command: int) -> None:
        """Which segments may come next, after canopen handled ``ccs``."""
        if self._buffer is None:
            self._segmented = None
        elif ccs in (REQUEST_UPLOAD, REQUEST_DOWNLOAD):
            self._segmented = ccs
        elif ccs == REQUEST_SEGMENT_UPLOAD and not self._buffer:
            self._segmented = self._buffer = None  # the last segment went out
        elif ccs == REQUEST_SEGMENT_DOWNLOAD and command & NO_MORE_DATA:
            self._segmented = self._buffer = None  # written: a stray segment must not rewrite

    def init_download(self, request: bytes) -> None:
        command, index, subindex = SDO_STRUCT.unpack_from(request)
        if command & EXPEDITED:  # the whole value is here: check it before canopen writes it
            size = 4 - ((command >> 2) & 0x3) if command & SIZE_SPECIFIED else 4
            data = bytes(request[4 : 4 + size])
            if not command & SIZE_SPECIFIED:  # unspecified: the object's own size
                data = data[: self._object_bytes(index, subindex) or size]
                request = bytes(request[:4]) + data.ljust(4, b"\0")
            self.check_download(index, subindex, data)
        super().init_download(request)

    def segmented_download(self, command: int, request: bytes) -> None:
        if command & NO_MORE_DATA and command & TOGGLE_BIT == self._toggle:
            last = 8 - ((command >> 1) & 0x7)
            whole = bytes(self._buffer or b"") + bytes(request[1:last])
            self.check_download(self._index, self._subindex, whole)
        super().segmented_download(command, request)

    def _object_bytes(self, index: int, subindex: int) -> int:
        obj = variable(self._node.object_dictionary, index, subindex)
        return len(obj) // 8 if obj is not None and obj.fixed_size else 0

    def _abort_request(self, index: int, subindex: int, code: int) -> None:
        self.send_response(struct.pack("<BHBL", RESPONSE_ABORTED, index, subindex, code))

    def abort(self, abort_code: int = 0x08000000) -> None:
        """canopen's abort, with 0:0 where no transfer was ever initiated; it ends the
        transfer (CiA 301)."""
        index = self._index if self._index is not None else 0
        subindex = self._subindex if self._subindex is not None else 0
        self._abort_request(index, subindex, abort_code)
        self._buffer, self._segmented = None, None

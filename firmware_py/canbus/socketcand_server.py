"""A python-can bus that is itself the hub: the program that opens it serves the socketcand
protocol to every other program on 127.0.0.1, and takes part in the bus like any of them.

Why: a lock-step cycle over ``exo bus-hub`` is a relay of four hand-overs (controller -> hub
-> HIL -> hub -> controller) and the hub's own work (asyncio and the text protocol, ~86 us a
cycle here). With the HIL serving the bus, a cycle is two hand-overs and the hub's work is
the HIL's parsing of the controller's few frames. The guarantees are ``jobs.bus_hub``'s:

* **one order**: the serving program's own frames, in the order it sends them, go out before
  it next reads (as ``socketcand_batching`` does on the client side), and each chunk read
  from a client is relayed as it is read; every client sees that one sequence, less its own
  frames, and the log records it;
* **one write per chunk** to each client; a client that reads slowly has its frames queued
  (the socket is non-blocking) and never stalls the bus;
* **nothing lost on disconnect**: a client's frames are relayed up to its end of stream, and
  at shutdown the server reads every client to its end after sending FIN.

Protocol (socketcand, raw mode) as ``jobs.bus_hub`` speaks it: ``< hi >``, ``< open CH >`` and
``< rawmode >`` answered ``< ok >``, ``< send ID LEN B0 .. >`` upstream, ``< frame ID
SECONDS.MICROS DATAHEX >`` downstream. Clients join with python-can's ``socketcand`` client
(``--can socketcand:127.0.0.1:PORT``).
"""

from __future__ import annotations

import contextlib
import select
import socket
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import can

from firmware_py.canbus.frame import DataFrame
from firmware_py.canbus.recording import LOG_CHANNEL, SimTimeLogWriter, bus_logger

HOST = "127.0.0.1"
READ_BYTES = 65536
RECEIVE_BUFFER_BYTES = 4 << 20
MAX_PARTIAL_BYTES = 4096  # an unterminated message longer than this is garbage: dropped
SHUTDOWN_DRAIN_S = 2.0


class _Client:
    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        self.raw = False
        self.partial = b""
        self.pending = bytearray()  # what the socket did not take yet
        self.open = True

    def write(self, data: bytes) -> None:
        if not self.open:
            return
        if self.pending:
            self.pending += data
            return
        try:
            sent = self.sock.send(data)
        except BlockingIOError:
            sent = 0
        except OSError:
            self.open = False
            return
        self.pending += data[sent:]

    def drain(self) -> None:
        try:
            sent = self.sock.send(self.pending)
        except BlockingIOError:
            return
        except OSError:
            self.open = False
            self.pending.clear()
            return
        del self.pending[:sent]


Frame = tuple[int, bool, bytes]  # (identifier, extended, data), as the protocol carries it


class Peer(Protocol):
    """A client connection as the protocol needs it: raw mode, and a way to answer."""

    raw: bool

    def write(self, data: bytes) -> None: ...


def parse_send(body: bytes) -> Frame:
    """``send ID LEN B0 ...`` -> (id, extended, data); raises ValueError when malformed."""
    parts = body.split()
    if len(parts) < 3 or parts[0] != b"send":
        raise ValueError(body)
    can_id = int(parts[1], 16)
    length = int(parts[2], 16)
    data = bytes([int(b, 16) for b in parts[3 : 3 + length]])
    if not 0 <= length <= 8 or len(data) != length or can_id > 0x1FFFFFFF:
        raise ValueError(body)
    return can_id, len(parts[1]) > 3, data


def serve_chunk(
    client: Peer, buffer: bytes, relay: Callable[[list[Frame]], None]
) -> tuple[bytes, int]:
    """Every complete ``< ... >`` message of ``buffer`` answered as a socketcand server does in
    raw mode: the frames of consecutive ``send`` commands relayed together (``relay``), in
    order with the answers to the other commands. Returns the incomplete rest (from its
    ``<``) and how many messages were malformed. ``exo bus-hub`` and the serving bus share
    it."""
    *complete, rest = buffer.split(b">")
    frames: list[Frame] = []
    malformed = 0
    for piece in complete:
        start = piece.find(b"<")
        if start < 0:
            continue  # no opening bracket: not a message
        body = piece[start + 1 :].strip()
        if body.startswith(b"send "):
            try:
                frames.append(parse_send(body))
            except ValueError:
                malformed += 1
                client.write(b"< error malformed send >")
            continue
        if frames:  # what came before this command goes first
            relay(frames)
            frames = []
        if body.startswith(b"open "):
            client.write(b"< ok >")
        elif body == b"rawmode":
            client.raw = True
            client.write(b"< ok >")
        elif body == b"echo":
            client.write(b"< echo >")
        else:
            malformed += 1
            client.write(b"< error unknown command >")
    if frames:
        relay(frames)
    start = rest.find(b"<")
    return (rest[start:] if start >= 0 else b""), malformed


def log_frames(log: can.Listener, frames: list[Frame], now: float) -> None:
    """A chunk's frames into a bus log, in order: lock-step logs take a data frame as it is,
    any other writer a ``can.Message`` stamped ``now``."""
    for can_id, extended, data in frames:
        if isinstance(log, SimTimeLogWriter) and not extended:
            log.write_frame(can_id, data)  # lock-step: no Message needed
            continue
        log.on_message_received(
            can.Message(
                timestamp=now,
                arbitration_id=can_id,
                is_extended_id=extended,
                data=data,
                channel=LOG_CHANNEL,
            )
        )


def frame_text(frames: list[Frame], stamp: bytes) -> bytes:
    """The ``< frame ... >`` messages of ``frames``, as one chunk."""
    return b"".join(
        [
            b"< frame %08X %b %b >" % (can_id, stamp, data.hex().upper().encode())
            if extended
            else b"< frame %03X %b %b >" % (can_id, stamp, data.hex().upper().encode())
            for can_id, extended, data in frames
        ]
    )


class SocketcandServerBus(can.BusABC):
    """The serving program's bus (``--can serve:HOST:PORT``, PORT 0: any free one)."""

    def __init__(
        self,
        channel: str = "can0",
        host: str = HOST,
        listen_port: int = 0,
        log_path: str | Path | None = None,
        lockstep_log: bool = False,
        **kwargs: Any,
    ) -> None:
        self.channel_info = f"socketcand server {host}:{listen_port}"
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        # inherited by every accepted socket: a client's frames leave its send queue at once
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
        self._listener.bind((host, listen_port))
        self._listener.listen(16)
        self._listener.setblocking(False)
        self.host, self.port = self._listener.getsockname()[:2]
        self._clients: list[_Client] = []
        self._outgoing: list[Frame] = []
        self._received: deque[can.Message] = deque()
        self._log = bus_logger(str(log_path), lockstep_log) if log_path is not None else None
        self.malformed = 0
        self.frames = 0
        super().__init__(channel=channel, **kwargs)

    @property
    def client_spec(self) -> str:
        """What another program passes as ``--can`` to join this bus."""
        return f"socketcand:{self.host}:{self.port}"

    # -- python-can ------------------------------------------------------------------------------
    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._outgoing.append((msg.arbitration_id, msg.is_extended_id, bytes(msg.data)))

    def flush(self) -> None:
        """Put this program's queued frames on the bus: to every client in one write, and in
        the log."""
        if not self._outgoing:
            return
        frames, self._outgoing = self._outgoing, []
        self._relay(None, frames)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        self.flush()  # whoever reads next may be waiting for what this program sent
        if not self._received:
            self._poll(timeout)
        return (self._received.popleft() if self._received else None), False

    def shutdown(self) -> None:
        """Send what is queued, then close every client in order (FIN, then read it to its
        end, relaying and logging what it still sends), then the log."""
        self.flush()
        for client in self._clients:
            with contextlib.suppress(OSError):
                client.sock.setblocking(True)
                if client.pending:
                    client.sock.sendall(client.pending)
                client.sock.shutdown(socket.SHUT_WR)
        deadline = time.monotonic() + SHUTDOWN_DRAIN_S
        while any(c.open for c in self._clients) and time.monotonic() < deadline:
            for client in [c for c in self._clients if c.open]:
                client.sock.settimeout(max(0.0, deadline - time.monotonic()))
                self._read(client)
        for client in self._clients:
            client.sock.close()
        self._listener.close()
        if self._log is not None:
            self._log.stop()
            self._log = None
        super().shutdown()

    # -- the hub -----------------------------------------------------------------------------------
    def _poll(self, timeout: float | None) -> None:
        readers = [self._listener, *[c.sock for c in self._clients if c.open]]
        writers = [c.sock for c in self._clients if c.open and c.pending]
        try:
            ready, writable, _ = select.select(readers, writers, [], timeout)
        except OSError as exc:
            raise can.CanOperationError(f"socketcand server: {exc}") from exc
        for client in self._clients:
            if client.sock in writable:
                client.drain()
        for sock in ready:
            if sock is self._listener:
                self._accept()
                continue
            client = next(c for c in self._clients if c.sock is sock)
            self._read(client)
        self._clients = [c for c in self._clients if c.open or c.pending]

    def _accept(self) -> None:
        with contextlib.suppress(BlockingIOError):
            sock, _ = self._listener.accept()
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.setblocking(False)
            client = _Client(sock)
            self._clients.append(client)
            client.write(b"< hi >")

    def _read(self, client: _Client) -> None:
        try:
            chunk = client.sock.recv(READ_BYTES)
        except (BlockingIOError, TimeoutError):
            return
        except OSError:
            chunk = b""
        if not chunk:  # end of stream: all it sent is relayed below already
            client.open = False
            return
        with contextlib.suppress(OSError):
            client.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_QUICKACK, 1)
        rest, malformed = serve_chunk(
            client, client.partial + chunk, lambda frames: self._relay(client, frames)
        )
        self.malformed += malformed
        client.partial = rest if len(rest) <= MAX_PARTIAL_BYTES else b""

    def _relay(self, sender: _Client | None, frames: list[Frame]) -> None:
        now = time.time()  # one time for the chunk: its frames came in together
        out = frame_text(frames, b"%.6f" % now)
        for client in self._clients:
            if client is not sender and client.raw:
                client.write(out)
        if sender is not None:  # the serving program receives every other program's frames
            for can_id, extended, data in frames:
                msg = (
                    DataFrame(can_id, bytearray(data))
                    if not extended
                    else can.Message(arbitration_id=can_id, is_extended_id=True, data=data)
                )
                msg.timestamp = now
                msg.channel = self.channel_info
                self._received.append(msg)
        self.frames += len(frames)
        if self._log is not None:
            log_frames(self._log, frames, now)

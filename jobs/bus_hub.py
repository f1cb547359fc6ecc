"""A local CAN bus hub that speaks the socketcand raw-mode protocol, bound to 127.0.0.1.

Machines without SocketCAN still need several processes on one bus. Each process joins with
python-can's built-in ``socketcand`` client (``--can socketcand:127.0.0.1:PORT``); the hub
relays every frame a client sends to every other client, as a CAN bus (and socketcand, whose
raw sockets do not see their own frames) would.

Guarantees, from a single-threaded event loop:

* **one order**: frames are stamped and forwarded in the order the hub reads them, and each
  client's stream is written in that order, so every client sees the same sequence;
* **one write per chunk**: the frames of one chunk a client's connection delivers (a batching
  client sends a cycle's frames together: ``firmware_py.canbus.socketcand_batching``) go to
  each other client in one write, so a lock-step cycle wakes each peer once, not once a frame;
* **nothing lost on disconnect**: every chunk a client's connection delivers is relayed as it
  is read (an ``asyncio.Protocol``, not a StreamReader, which would drop buffered data on a
  reset), and a client's end of stream (FIN) closes its connection only after all it sent has
  been relayed. A client that closes its socket with frames still unread resets the connection
  instead, and a TCP reset discards data the hub's kernel held but had not yet handed over:
  ``firmware_py.canbus.transport.close_bus`` closes in order (FIN, then read to the end);
* optionally, every frame is written to a candump log (python-can's writer) in that order.

Protocol (socketcand, raw mode): the server greets ``< hi >``, the client sends
``< open CHANNEL >`` and ``< rawmode >`` (each answered ``< ok >``), then
``< send ID LEN B0 B1 ... >`` (hex) upstream, and the server sends
``< frame ID SECONDS.MICROS DATAHEX >`` downstream.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import can

from firmware_py.canbus.recording import bus_logger
from firmware_py.canbus.socketcand_server import Frame, frame_text, log_frames, serve_chunk

HOST = "127.0.0.1"
RECEIVE_BUFFER_BYTES = 4 << 20
DEFAULT_PORT = 29536


class _ClientProtocol(asyncio.Protocol):
    """One client connection. ``data_received`` handles every chunk as the loop reads it:
    asyncio's StreamReader would raise a connection reset *before* handing over data it had
    already buffered, and a client that closes with unread frames in its own receive buffer
    (a pure sender does) resets the connection. With a protocol nothing read is ever lost."""

    def __init__(self, hub: BusHub) -> None:
        self.hub = hub
        self.transport: asyncio.Transport | None = None
        self.raw = False
        self.frames_in = 0
        self._buffer = b""

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        assert isinstance(transport, asyncio.Transport)
        self.transport = transport
        self.hub._clients.append(self)
        self.hub.stats.clients_seen += 1
        transport.write(b"< hi >")

    def data_received(self, data: bytes) -> None:
        self._buffer = self.hub._handle(self, self._buffer + data)

    def eof_received(self) -> bool:
        """The client closed its sending side: all it sent is relayed; close ours."""
        return False

    def connection_lost(self, exc: Exception | None) -> None:
        if self in self.hub._clients:
            self.hub._clients.remove(self)
        self.transport = None

    def write(self, data: bytes) -> None:
        if self.transport is not None and not self.transport.is_closing():
            self.transport.write(data)


@dataclass
class HubStats:
    frames: int = 0
    clients_seen: int = 0
    malformed: int = 0
    started: float = field(default_factory=time.monotonic)


class BusHub:
    """The hub; ``await serve()`` runs it, ``stop()`` ends it."""

    def __init__(
        self, port: int = DEFAULT_PORT, log_path: Path | None = None, lockstep_log: bool = False
    ) -> None:
        self.port = port
        self.log_path = log_path
        self.lockstep_log = lockstep_log
        self.stats = HubStats()
        self._clients: list[_ClientProtocol] = []
        self._server: asyncio.AbstractServer | None = None
        self._log: can.Listener | None = None

    async def start(self) -> int:
        """Bind and listen; returns the port (useful with port 0)."""
        if self.log_path is not None:
            # candump format for *.log; in lock-step stamped with simulated (SYNC) time
            self._log = bus_logger(str(self.log_path), self.lockstep_log)
        loop = asyncio.get_running_loop()
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        # A large receive window, inherited by every accepted socket before its handshake: a
        # client's frames then leave its send queue at once. A client that closes with unread
        # frames in its own receive buffer resets the connection, and a reset discards
        # whatever the client's kernel had not sent yet.
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
        listener.bind((HOST, self.port))
        self._server = await loop.create_server(lambda: _ClientProtocol(self), sock=listener)
        self.port = self._server.sockets[0].getsockname()[1]
        return self.port

    async def serve(self) -> None:
        if self._server is None:
            await self.start()
        assert self._server is not None
        async with self._server:
            with contextlib.suppress(asyncio.CancelledError):
                await self._server.serve_forever()
        self.close_log()

    def close_log(self) -> None:
        if self._log is not None:
            self._log.stop()
            self._log = None

    def _handle(self, client: _ClientProtocol, buffer: bytes) -> bytes:
        """Process every complete ``< ... >`` message; return the incomplete rest. The frames
        of the chunk are relayed together, after it is read."""
        rest, malformed = serve_chunk(
            buffer=buffer, client=client, relay=lambda f: self._relay(client, f)
        )
        self.stats.malformed += malformed
        return rest

    def _relay(self, sender: _ClientProtocol, frames: list[Frame]) -> None:
        now = time.time()  # one receive time for the chunk: its frames came in together
        out = frame_text(frames, b"%.6f" % now)
        self.stats.frames += len(frames)
        sender.frames_in += len(frames)
        for c in self._clients:
            if c is not sender and c.raw:
                c.write(out)
        if self._log is not None:
            log_frames(self._log, frames, now)

    def stop(self) -> None:
        if self._server is not None:
            self._server.close()


def run_hub(
    port: int = DEFAULT_PORT,
    log_path: Path | None = None,
    ready: Callable[[int], None] | None = None,
) -> HubStats:
    """Run a hub in this thread until interrupted; ``ready(port)`` is called once listening."""
    hub = BusHub(port, log_path)

    async def main() -> None:
        bound = await hub.start()
        if ready is not None:
            ready(bound)
        await hub.serve()

    with contextlib.suppress(KeyboardInterrupt):
        asyncio.run(main())
    hub.close_log()
    return hub.stats

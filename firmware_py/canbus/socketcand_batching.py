"""python-can's socketcand client, with the frames a program sends between two reads written
to the socket at once.

**Where python-can falls short.** Its ``SocketCanDaemonBus.send`` writes every frame to the TCP
socket on its own. Each write wakes the server; in lock-step the hub, the HIL and the
controller take turns on one CPU (``hil.run`` pins them there), so the server runs inside the
sender's ``sendall``: measured over the hub, 87 us per write from the controller and 107 us
from the HIL, about 500 us of every 1 ms cycle for its ~5 frames.

``BatchingSocketcandBus`` queues the frames ``send`` is given and writes them as one segment
just before the bus is read (``recv``) and when it is shut down or flushed. A program that
reads the bus after it sends, as the controller's master and the HIL's node set always do (the
master waits for the TPDOs its SYNC asks for, the nodes wait for the next frame), thus puts a
cycle's frames on the wire together, in their order, with one wake-up of the server. A program
that sends and does not read must call ``flush``; ``firmware_py.canbus.transport.close_bus``
does. The server sees the same socketcand stream it would have seen frame by frame
(``exo bus-hub`` or a real ``socketcand``).
"""

from __future__ import annotations

import contextlib
import socket
from typing import Any

import can
from can.interfaces.socketcand.socketcand import (
    SocketCanDaemonBus,
    convert_can_message_to_ascii_message,
)


class BatchingSocketcandBus(SocketCanDaemonBus):
    """A socketcand client whose sends go out together, before the next read."""

    def __init__(self, channel: str, host: str, port: int, **kwargs: Any) -> None:
        self._outgoing: list[str] = []
        self._tune = bool(kwargs.get("tcp_tune", False))
        super().__init__(channel, host, port, **kwargs)

    @property
    def _sock(self) -> socket.socket:
        return self._SocketCanDaemonBus__socket  # type: ignore[attr-defined]

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._outgoing.append(convert_can_message_to_ascii_message(msg))

    def flush(self) -> None:
        """Write the queued frames, in their order, as one segment."""
        if not self._outgoing:
            return
        data = "".join(self._outgoing).encode("ascii")
        self._outgoing.clear()
        try:
            self._sock.sendall(data)
        except OSError as exc:
            raise can.CanOperationError(f"socketcand send failed: {exc}") from exc
        if self._tune:
            self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_QUICKACK, 1)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        self.flush()  # whoever reads next may be waiting for what this program sent
        return super()._recv_internal(timeout)

    def shutdown(self) -> None:
        with contextlib.suppress(can.CanOperationError):  # the server is gone: no one to tell
            self.flush()
        super().shutdown()

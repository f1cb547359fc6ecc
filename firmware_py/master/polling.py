"""The master reads its bus in its own thread, during boot as in the run loop.

canopen's SDO client sends a request and blocks on a queue that a ``can.Notifier`` thread fills
from the bus. The master needs no such thread: while it waits for an answer it reads the bus
itself and feeds every frame to the ``canopen.Network`` (``BusPump``), so boot and run are one
thread on every transport (SocketCAN, the hub, the in-memory bus), and on the in-memory bus,
where the answer is already queued when the request returns, nothing waits at all.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import canopen
from canopen.objectdictionary import ObjectDictionary
from canopen.sdo import SdoClient
from canopen.sdo.exceptions import SdoCommunicationError

PUMP_SLICE_S = 0.05  # longest single read while waiting, so deadlines are kept


class BusPump:
    """Reads the network's bus in the caller's thread and hands each frame to canopen.

    ``heartbeat_s``: while it waits, the master's own heartbeat goes out at that wall-clock
    period (real time, where the drives' consumers count wall time during boot); None in
    lock-step, where no node's clock moves before the first SYNC and the boot sends its
    heartbeats at fixed points (``NetworkBoot``), so the bus log stays the same on every
    transport."""

    def __init__(
        self,
        network: canopen.Network,
        heartbeat: Callable[[], None] | None = None,
        heartbeat_s: float | None = None,
    ) -> None:
        self.network = network
        self.heartbeat = heartbeat
        self.heartbeat_s = heartbeat_s
        self._next_beat = time.monotonic()

    def beat_if_due(self) -> None:
        if self.heartbeat is None or self.heartbeat_s is None:
            return
        now = time.monotonic()
        if now >= self._next_beat:
            self.heartbeat()
            self._next_beat = now + self.heartbeat_s

    def once(self, timeout: float) -> bool:
        """Read one frame (waiting up to ``timeout``); False when none came."""
        msg = self.network.bus.recv(timeout)
        if msg is None:
            return False
        if not (msg.is_error_frame or msg.is_remote_frame):
            self.network.notify(msg.arbitration_id, msg.data, msg.timestamp)
        return True

    def until(self, done: Callable[[], bool], timeout: float) -> bool:
        """Read frames until ``done()`` or ``timeout`` seconds; returns ``done()``."""
        deadline = time.monotonic() + timeout
        while not done():
            self.beat_if_due()
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return done()
            slice_s = (
                PUMP_SLICE_S if self.heartbeat_s is None else min(PUMP_SLICE_S, self.heartbeat_s)
            )
            self.once(min(remaining, slice_s))
        return True


class PolledSdoClient(SdoClient):
    """canopen's SDO client, reading the bus itself while it waits for the server's answer."""

    def __init__(self, rx_cobid: int, tx_cobid: int, od: ObjectDictionary, pump: BusPump) -> None:
        super().__init__(rx_cobid, tx_cobid, od)
        self.pump = pump

    def read_response(self) -> bytes:
        if not self.pump.until(lambda: not self.responses.empty(), self.RESPONSE_TIMEOUT):
            raise SdoCommunicationError("No SDO response received")
        return super().read_response()  # the answer is queued: no wait


class PolledRemoteNode(canopen.RemoteNode):
    """A ``canopen.RemoteNode`` whose SDO channels are ``PolledSdoClient``s."""

    def __init__(self, node_id: int, od: ObjectDictionary, pump: BusPump) -> None:
        self.pump = pump  # before RemoteNode.__init__, which adds the default SDO channel
        super().__init__(node_id, od)

    def add_sdo(self, rx_cobid: int, tx_cobid: int) -> SdoClient:
        client = PolledSdoClient(rx_cobid, tx_cobid, self.object_dictionary, self.pump)
        self.sdo_channels.append(client)
        if self.has_network():
            self.network.subscribe(client.tx_cobid, client.on_response)
        return client

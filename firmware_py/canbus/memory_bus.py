"""A CAN bus in memory, for one thread: every frame is delivered at once, in one order.

The in-process engine (``jobs.engine``) puts the controller's master and the HIL's emulated
nodes on one of these. It is a python-can bus (``can.BusABC``, interface ``exo_memory``,
``--can virtual``), so neither side knows it is not SocketCAN:

* **one wire, one order**: a ``MemoryWire`` holds the frames in flight. ``send`` appends the frame
  and, unless a delivery is already under way further up the call stack, hands the frames to
  every other bus on the wire, oldest first. A frame sent while another is being delivered (an
  SDO answer, the TPDOs a SYNC triggers) is delivered after it: breadth first, in the order the
  frames were sent, as a single CAN bus serialises them. Every bus on the wire, recorders
  included, sees the same sequence.
* **push or pull**: a bus with listeners (``add_listener``: the HIL's node set, a bus-log
  writer, a canopen ``Network``'s listeners) has each frame handed to them as it is delivered,
  in the sender's call stack, instead of through a ``can.Notifier`` thread; a bus without
  listeners queues its frames for ``recv`` (the master's run loop).
* **no copies**: python-can's ``virtual`` bus deep-copies every frame for every receiver and
  hands it across threads through a ``queue.Queue`` (measured here: 2.3 s of a 19.6 s run in
  ``deepcopy``, 8.5 s in lock waits). Here the sender's ``can.Message`` is handed to every
  receiver as it is, with its ``timestamp`` and ``channel`` set: a sender must not change a
  frame after sending it, and receivers read it only, as python-can's and canopen's own
  listeners do.

One thread: nothing here is locked, and a ``recv`` with no timeout on an empty queue is an error
(nothing else could ever fill it). A listener that raises is detached, as a crashed node falls
silent, and its exception kept in ``MemoryBus.failures`` for the owner to report.
"""

from __future__ import annotations

import contextlib
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import can

DEFAULT_CHANNEL = "exo"
#: a receiving bus, how it takes a frame, and the listener that is (None: the bus's own)
_Sink = tuple["MemoryBus", Callable[[can.Message], None], "can.Listener | None"]


class MemoryWire:
    """The medium: the buses on it and the frames in flight."""

    def __init__(self, name: str = DEFAULT_CHANNEL) -> None:
        self.name = name
        self.buses: list[MemoryBus] = []
        self.frames = 0  # frames carried so far
        self.in_flight: deque[tuple[MemoryBus, can.Message]] = deque()
        self.delivering = False  # a delivery loop is under way further up the call stack
        # by sender: (receiving bus, how it takes a frame, the listener or None) for every bus
        # that takes the sender's frames. A bus without filters takes them straight into its
        # queue (the deque's own append) or its listeners' ``on_message_received``: a frame
        # costs no Python call of the bus's own per receiver.
        self.sinks: dict[MemoryBus, list[_Sink]] = {}

    def connect(self, bus: MemoryBus) -> None:
        self.buses.append(bus)
        self.rewire()

    def disconnect(self, bus: MemoryBus) -> None:
        if bus in self.buses:
            self.buses.remove(bus)
        self.rewire()

    def rewire(self) -> None:
        """Recompute how each bus takes frames (a listener or a filter was added)."""
        sinks = [(bus, sink) for bus in self.buses for sink in bus._sinks()]
        self.sinks = {
            sender: [
                (bus, take, listener)
                for bus, (take, listener) in sinks
                if bus is not sender or bus.receive_own_messages
            ]
            for sender in self.buses
        }

    def deliver(self) -> None:
        """Hand the frames in flight to every bus that takes them, oldest first, including
        those sent meanwhile (``MemoryBus.send`` queues them and calls this unless a delivery
        is already under way)."""
        self.delivering = True
        try:
            in_flight = self.in_flight
            while in_flight:
                source, frame = in_flight.popleft()
                self.frames += 1
                for bus, take, listener in self.sinks.get(source, ()):
                    try:
                        take(frame)
                    except Exception as exc:
                        if listener is None:
                            raise
                        bus.listener_failed(listener, exc)
        finally:
            self.delivering = False


_WIRES: dict[str, MemoryWire] = {}


def wire(channel: str) -> MemoryWire:
    """The wire of ``channel`` in this process (created on first use)."""
    found = _WIRES.get(channel)
    if found is None:
        found = _WIRES[channel] = MemoryWire(channel)
    return found


def release_wire(channel: str) -> None:
    """Forget ``channel``'s wire: the next bus on that channel starts a new one."""
    _WIRES.pop(channel, None)


class MemoryBus(can.BusABC):
    """One node's connection to a ``MemoryWire``."""

    #: a sent frame is delivered before ``send`` returns: in one thread, a frame that is not
    #: queued when a reader looks will not come by waiting (the lock-step master uses it)
    delivers_at_once = True

    def __init__(
        self,
        channel: str = DEFAULT_CHANNEL,
        wire_: MemoryWire | None = None,
        receive_own_messages: bool = False,
        can_filters: can.typechecking.CanFilters | None = None,
        **kwargs: Any,
    ) -> None:
        self.wire = wire_ if wire_ is not None else wire(str(channel))
        self.channel = self.wire.name  # as python-can's SocketCAN bus names its own
        self.channel_info = f"in-memory bus {self.wire.name!r}"
        self.receive_own_messages = receive_own_messages
        self.listeners: list[can.Listener] = []
        self.failures: list[tuple[can.Listener, BaseException]] = []
        self._queue: deque[can.Message] = deque()
        super().__init__(channel=self.wire.name, can_filters=can_filters, **kwargs)
        self.wire.connect(self)

    # -- delivery -------------------------------------------------------------------------------
    def add_listener(self, listener: can.Listener) -> None:
        """Hand every frame to ``listener`` as it is delivered (instead of queueing it)."""
        self.listeners.append(listener)
        self.wire.rewire()

    def set_filters(self, filters: can.typechecking.CanFilters | None = None) -> None:
        super().set_filters(filters)
        if hasattr(self, "wire"):  # BusABC.__init__ sets the first filters before the wire
            self.wire.rewire()

    def _sinks(self) -> list[tuple[Callable[[can.Message], None], can.Listener | None]]:
        """How this bus takes a frame: into its queue or to each listener, directly where it
        has no filters; through ``_filtered`` where it has."""
        if self._filters is not None:
            return [(self._filtered, None)]
        if not self.listeners:
            return [(self._queue.append, None)]
        return [(listener.on_message_received, listener) for listener in self.listeners]

    def _filtered(self, msg: can.Message) -> None:
        if not self._matches_filters(msg):
            return
        if not self.listeners:
            self._queue.append(msg)
            return
        for listener in list(self.listeners):
            try:
                listener.on_message_received(msg)
            except Exception as exc:
                self.listener_failed(listener, exc)

    def listener_failed(self, listener: can.Listener, exc: Exception) -> None:
        """A listener raised on a frame: it is detached, as a crashed node falls silent, and
        its exception kept in ``failures`` for the owner to report; the other receivers of the
        frame still get it."""
        if listener not in self.listeners:
            return
        self.listeners.remove(listener)
        self.failures.append((listener, exc))
        with contextlib.suppress(NotImplementedError):  # python-can's default: no handler
            listener.on_error(exc)
        self.wire.rewire()

    @property
    def queued(self) -> deque[can.Message]:
        """The frames waiting for ``recv``, oldest first. A reader in this bus's thread may take
        them from here directly (``popleft``): the lock-step master does, a call less a frame."""
        return self._queue

    # -- python-can ------------------------------------------------------------------------------
    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._is_shutdown:
            raise can.CanOperationError(f"{self.channel_info} is shut down")
        wire = self.wire
        msg.timestamp = time.time()
        msg.channel = wire.name
        wire.in_flight.append((self, msg))
        if not wire.delivering:  # else the delivery further up the stack takes it, in order
            wire.deliver()

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """The oldest queued frame. Filters were applied on delivery. In one thread an empty
        queue stays empty, so a timeout is only waited out (real-time pacing)."""
        if self._queue:
            return self._queue.popleft()
        if timeout is None:
            raise can.CanOperationError(
                "recv() without a timeout on an empty in-memory bus would wait forever: "
                "nothing else runs in this thread"
            )
        if timeout > 0.0:
            time.sleep(timeout)
        return self._queue.popleft() if self._queue else None

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self.recv(timeout), True

    def fileno(self) -> int:
        return -1  # nothing to select on

    def shutdown(self) -> None:
        self.wire.disconnect(self)
        self._queue.clear()
        super().shutdown()

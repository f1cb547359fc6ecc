"""Emulated nodes on the in-memory bus, for the CANopen tests: one thread, no waiting.

The node set takes each frame as it is sent (``firmware_py.canbus.memory_bus``), so a test's
SDO request is answered, and a SYNC processed, before ``send`` returns.
"""

from __future__ import annotations

import itertools
import time
from contextlib import contextmanager

import can
import canopen

from firmware_py.canbus.memory_bus import MemoryBus, release_wire
from hil.bus_node_set import HilNodeSet
from hil.rig import Rig, RigConfig

_channels = itertools.count()


def new_channel() -> str:
    return f"test-{next(_channels)}-{time.monotonic_ns()}"


def standing_rig(strides: int = 4, stand_s: float = 5.0) -> Rig:
    return Rig(RigConfig(gait_cycles=strides, stand_s=stand_s))


@contextmanager
def hil_on_memory_bus(channel: str, rig: Rig | None = None, drive_od=None, prepare=None):
    """The HIL node set on ``channel``, powered on, until the block ends."""
    bus = MemoryBus(channel)
    nodes = HilNodeSet(bus, rig or standing_rig(), drive_od)
    if prepare is not None:
        prepare(nodes)
    bus.add_listener(nodes)
    nodes.attach()
    try:
        yield nodes
    finally:
        bus.shutdown()
        release_wire(channel)
    if bus.failures:
        raise bus.failures[0][1]


@contextmanager
def client_network(channel: str):
    """A canopen network whose listeners take the frames as they come, as a test's master."""
    bus = MemoryBus(channel)
    network = canopen.Network(bus)
    for listener in network.listeners:
        bus.add_listener(listener)
    try:
        yield network, bus
    finally:
        bus.shutdown()


class FrameCollector(can.Listener):
    def __init__(self) -> None:
        self.frames: list[can.Message] = []

    def on_message_received(self, msg: can.Message) -> None:
        self.frames.append(msg)

    def with_id(self, cob_id: int) -> list[can.Message]:
        return [m for m in self.frames if m.arbitration_id == cob_id]


@contextmanager
def collecting(channel: str):
    """Every frame on ``channel`` from now until the block ends, seen by a bus of its own."""
    bus = MemoryBus(channel)
    collector = FrameCollector()
    bus.add_listener(collector)
    try:
        yield collector
    finally:
        bus.shutdown()


class KernelTimedMemoryBus(MemoryBus):
    """The in-memory bus with a stand-in for SocketCAN's broadcast manager, for the master's
    kernel-SYNC path on a machine without SocketCAN: ``send_periodic`` starts a timer whose
    frames go out from a bus of their own (as the BCM's socket is not the master's) whenever
    ``recv`` finds them due on the wall clock, however late the master reads. The real one
    runs in ``tests/test_socketcan_vm.py``.

    One thread carries the HIL's work too: a SYNC that fires runs the emulated nodes inside the
    master's ``recv`` (the rig's work at a stride's start takes several ms), which a separate
    HIL process would not cost it. So the timer runs ``slowdown`` times slower than asked (5:
    a SYNC every 5 ms of wall clock): the master answers its SYNCs within the drives' margin
    (their heartbeat consumer allows 10 SYNCs, the master beats every 5: a stall of 25 ms
    here) on a shared machine, as on hardware, where SCHED_FIFO is what keeps it punctual
    at 1 ms."""

    def __init__(self, channel: str, slowdown: float = 5.0, **kwargs) -> None:
        super().__init__(channel, **kwargs)
        self.slowdown = slowdown
        self._timer_bus: MemoryBus | None = None
        self._periodic: tuple[can.Message, float] | None = None
        self._next_due = 0.0
        self.timer_frames = 0

    def send_periodic(self, msgs, period, duration=None, store_task=True, **kwargs):
        self._timer_bus = MemoryBus(self.channel)
        self._periodic = (msgs, period * self.slowdown)
        self._next_due = time.perf_counter()
        bus = self

        class Task:
            def stop(self) -> None:
                bus._periodic = None

        return Task()

    def _fire_due(self) -> None:
        while self._periodic is not None and time.perf_counter() >= self._next_due:
            msg, period = self._periodic
            self._timer_bus.send(
                can.Message(arbitration_id=msg.arbitration_id, data=msg.data, is_extended_id=False)
            )
            self.timer_frames += 1
            self._next_due += period

    def recv(self, timeout=None):
        self._fire_due()
        if self._queue or self._periodic is None:
            return super().recv(timeout)
        wait = max(
            0.0, min(timeout if timeout is not None else 1.0, self._next_due - time.perf_counter())
        )
        time.sleep(wait)
        self._fire_due()
        return self._queue.popleft() if self._queue else None

    def shutdown(self) -> None:
        if self._timer_bus is not None:
            self._timer_bus.shutdown()
        super().shutdown()

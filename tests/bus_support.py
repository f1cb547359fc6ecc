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

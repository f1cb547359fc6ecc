"""The sensor nodes: one IMU node per leg (shank and foot), one two-channel load-cell amplifier.

Both sample the rig at their own rates and publish into their dictionaries; their TPDOs (sent by
the PDO engine of ``hil.nodes.base``) carry the latest sample, as a real node's would: the load
cell's on every SYNC, the IMUs' as their samples arrive.
"""

from __future__ import annotations

import random
import struct
from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

from firmware_py.canbus import plan
from firmware_py.core.bounds import clamp
from hil.nodes.base import EmulatedNode
from hil.plant.sensors import ImuSample


class ImuPort(Protocol):
    """A leg's IMUs in the rig (``hil.plant.sensors.LegImu``)."""

    def arrivals(self, t: float) -> Sequence[ImuSample]:
        """The leg's IMU samples that have reached the bus by ``t`` (sensor frame), in order."""
        ...


class ForcePort(Protocol):
    """A leg's heel load cell in the rig (``hil.rig.LegWorld``)."""

    def load_cell_force(self) -> float:
        """Cable force at the heel load cell now, N, as the amplifier digitises it."""
        ...


def _i16(value: float, scale: float) -> bytes:
    return struct.pack("<h", clamp(round(value / scale), -32768, 32767))


class ImuNode(EmulatedNode):
    """A leg's two IMUs on their own 100 Hz clock (``hil.plant.sensors.LegImu``).

    A sample goes out as it arrives, in an event-driven TPDO (transmission type 255), in the
    SYNC period it reaches the bus: the node does not sample on the SYNC, so the controller sees
    the IMU's own clock, drift, latency, jitter and dropped samples, as it would on a real bus.
    """

    __slots__ = ("_drops", "drop_share", "frozen", "port", "samples", "side")

    def __init__(self, spec: plan.Node, od: str | Path, port: ImuPort, serial: int = 1) -> None:
        super().__init__(spec, od, serial)
        assert spec.side is not None
        self.side = spec.side
        self.port = port
        self.samples = 0
        self.drop_share = 0.0  # an injected fault: this share of the frames is lost
        self.frozen = False  # an injected fault: the sensor repeats its last values
        self._drops = random.Random(spec.node_id)

    def device_step(self, t: float) -> None:
        for sample in self.port.arrivals(t):
            if self.drop_share and self._drops.random() < self.drop_share:
                self.samples = (self.samples + 1) & 0xFFFF
                continue  # sampled, never on the bus
            if self.frozen:  # the frame goes out, with the values of the last one
                self.request_event_tpdos()
                continue
            self._store(0x2100, 1, _i16(sample.shank, plan.IMU_ANGLE_SCALE))
            self._store(0x2100, 2, _i16(sample.shank_rate, plan.IMU_RATE_SCALE))
            self._store(0x2101, 1, _i16(sample.foot, plan.IMU_ANGLE_SCALE))
            self._store(0x2101, 2, _i16(sample.foot_rate, plan.IMU_RATE_SCALE))
            self.samples = (self.samples + 1) & 0xFFFF
            self._store(0x2102, 0, struct.pack("<H", self.samples))
            self.request_event_tpdos()


FULL_SCALE = struct.pack("<h", 0x7FFF)  # INTEGER16's largest reading
AI_OFFSET = 0x6124  # CiA 404 analog input offset, per channel, in the PDO's force units


class LoadCellNode(EmulatedNode):
    """Both heel load cells, sampled on every SYNC (1 kHz), CiA 404 analog inputs 0x7130:
    channel 1 the left leg's, channel 2 the right's (``ports``, in that order)."""

    __slots__ = ("_offsets_n", "channels", "saturated", "stuck_n")

    WATCHED_OBJECTS = frozenset({AI_OFFSET})

    def __init__(
        self,
        spec: plan.Node,
        od: str | Path,
        ports: tuple[ForcePort, ForcePort],
        serial: int = 1,
    ) -> None:
        super().__init__(spec, od, serial)
        self.channels = tuple(enumerate(ports, start=1))
        self.saturated: set[int] = set()  # an injected fault: channels stuck at full scale
        self.stuck_n: dict[int, float] = {}  # an injected fault: channels stuck at a reading
        self._offsets_n: dict[int, float] = {}  # AI_OFFSET in N, read once per write
        self.device_reset(application=True)

    def device_reset(self, application: bool) -> None:
        self._load_offsets()

    def on_object_written(self, index: int, subindex: int, data: bytes) -> None:
        self._load_offsets()  # AI_OFFSET, the one watched

    def _load_offsets(self) -> None:
        self._offsets_n = {
            channel: struct.unpack("<i", self.raw(AI_OFFSET, channel))[0] * plan.FORCE_SCALE
            for channel, _ in self.channels
        }

    def device_step(self, t: float) -> None:
        offsets = self._offsets_n
        for channel, port in self.channels:
            force = port.load_cell_force() - offsets[channel]
            if channel in self.saturated:
                self._store(0x7130, channel, FULL_SCALE)
                continue
            force = self.stuck_n.get(channel, force) if self.stuck_n else force
            self._store(0x7130, channel, _i16(force, plan.FORCE_SCALE))

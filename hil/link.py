"""The rig's side of the CAN wire, where faults of the bus itself are injected.

Every frame the emulated nodes send goes out through ``Link.send`` (it is the bus canopen's
``Network`` of the node set writes to), and every frame they take passes ``Link.passes``. A
healthy link does nothing to either. Faults (``hil.faults``), each from its onset on:

* **loss** (``bus-loss:RATE``): each frame, either way, is lost with probability RATE (a
  seeded draw, so a run repeats): what a failing transceiver or a broken shield does;
* **silence** (``bus-burst:MS``, ``babbling-node``): nothing passes either way until a time
  (a loose connector for MS milliseconds; for a babbling node, which never stops, forever);
* **latency** (``bus-latency:MS``): the nodes' frames reach the bus MS ms late, in order (an
  overloaded gateway between the rig's nodes and the controller);
* **truncation** (``pdo-corrupt``): a node's TPDOs go out one byte short (a mapping gone
  wrong in the node's firmware);
* **babble**: ``BABBLE_FRAMES_PER_MS`` frames of the highest priority (COB-ID 0x001, unused by
  CiA 301's predefined connection set) every millisecond: at 1 Mbit/s that is the whole bus
  (``firmware_py.canbus.busload``: 135 bits for an 8-byte frame, worst case), so every other
  frame loses arbitration, and to the controller it is lost.

The SYNC is the rig's clock in lock-step: the world always advances on it, and a lost SYNC
shows as the loss of everything its cycle would have carried (the node set drops the cycle's
frames and the frames to the nodes alike), which is what a node that missed it would show.
"""

from __future__ import annotations

import math
import random
from collections import deque
from collections.abc import Callable

import can

from firmware_py.canbus import plan
from firmware_py.canbus.busload import worst_case_bits
from firmware_py.canbus.frame import DataFrame


def deadline_cob_ids() -> frozenset[int]:
    """The nodes' frames the controller expects every cycle: losing one is seen at once; a
    lost heartbeat or IMU frame is ridden through by design (two heartbeat periods, IMU
    dropouts). By the installed plan's COB-IDs."""
    return frozenset(
        p.cob_id for p in plan.PDOS if p.trigger == "sync" and p.producer != "controller"
    )


BABBLE_COB_ID = 0x001
BABBLE_FRAMES_PER_MS = 1_000 // worst_case_bits(8)  # 1 Mbit/s: 1000 bits per millisecond


class Link:
    """Between the node set's canopen network and the bus."""

    def __init__(self, bus: can.BusABC, seed: int = 0) -> None:
        self.bus = bus
        self.t = 0.0  # simulated time, set by the node set on every SYNC
        self.loss_share = 0.0
        self.silent_until = -math.inf
        self.latency_s = 0.0
        self.truncated: set[int] = set()  # COB-IDs sent one byte short
        self.babbling = False
        self._delayed: deque[tuple[float, can.Message]] = deque()
        self._draws = random.Random(seed)
        self._babble_count = 0
        self._deadline_cob_ids = deadline_cob_ids()
        #: called with the time of the first frame a fault has cost (the report's effect)
        self.on_first_loss: Callable[[float], None] | None = None
        #: no fault injected yet: every frame passes untouched, and the checks below are
        #: skipped (7,000 frames a simulated second go through here)
        self.healthy = True

    # -- what canopen's Network calls ----------------------------------------------------------
    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self.healthy:
            self.bus.send(msg)
            return
        if self.truncated and msg.arbitration_id in self.truncated:
            msg = DataFrame(msg.arbitration_id, bytes(msg.data[:-1]))
        if self._lost(report=msg.arbitration_id in self._deadline_cob_ids):
            return
        if self.latency_s > 0.0:
            self._delayed.append((self.t + self.latency_s, msg))
            return
        self.bus.send(msg)

    # What else canopen's ``Network`` asks of its bus, delegated by name. Not by a
    # ``__getattr__``: a class with one loses CPython 3.11's specialised attribute loads on
    # every access of its own fields (``healthy``, ``bus``: twice a frame here), 1.5 % of a
    # lock-step cycle, counted.
    @property
    def channel_info(self) -> str:
        return self.bus.channel_info

    def send_periodic(self, *args, **kwargs) -> can.broadcastmanager.CyclicSendTaskABC:
        return self.bus.send_periodic(*args, **kwargs)

    def shutdown(self) -> None:
        self.bus.shutdown()

    # -- frames to the nodes -------------------------------------------------------------------
    def passes(self, msg: can.Message) -> bool:
        """Whether a frame on the bus reaches the rig's nodes (the SYNC always: see above)."""
        if self.healthy:
            return True
        return msg.arbitration_id == plan.SYNC_COB_ID or not self._lost()

    def sync_lost(self) -> bool:
        """Whether this SYNC's cycle is lost to the nodes (silence, or a draw of the loss)."""
        return not self.healthy and self._lost(report=True)

    def _lost(self, report: bool = False) -> bool:
        """One frame's fate. ``report``: a loss the controller can see (a TPDO it waits for
        every cycle, or a SYNC and so its cycle's answers) is the fault's first effect; a
        lost command goes unseen (no RPDO deadline monitoring in this plan: the drive keeps
        its last target one period more)."""
        lost = self.t < self.silent_until or (
            self.loss_share > 0.0 and self._draws.random() < self.loss_share
        )
        if lost and report and self.on_first_loss is not None:
            self.on_first_loss(self.t)
            self.on_first_loss = None
        return lost

    # -- each SYNC -------------------------------------------------------------------------------
    def on_sync(self, t: float) -> None:
        """Time moves on: frames whose latency is served go out, a babbler fills the bus."""
        self.t = t
        if self.healthy:
            return
        delayed = self._delayed
        while delayed and delayed[0][0] <= t + 1e-9:
            self.bus.send(delayed.popleft()[1])
        if self.babbling:
            for _ in range(BABBLE_FRAMES_PER_MS):
                self._babble_count = (self._babble_count + 1) & 0xFFFFFFFF
                data = self._babble_count.to_bytes(4, "little") * 2
                self.bus.send(DataFrame(BABBLE_COB_ID, data))

    # -- faults ----------------------------------------------------------------------------------
    def lose(self, share: float) -> None:
        self.healthy = False
        self.loss_share = share

    def silence(self, duration_s: float) -> None:
        self.healthy = False
        self.silent_until = self.t + duration_s

    def delay(self, latency_s: float) -> None:
        self.healthy = False
        self.latency_s = latency_s

    def truncate(self, cob_ids: set[int]) -> None:
        self.healthy = False
        self.truncated |= cob_ids

    def babble(self) -> None:
        self.healthy = False
        self.babbling = True
        self.silence(math.inf)

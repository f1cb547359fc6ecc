"""Bus logs: candump files (python-can's format), stamped with simulated time in lock-step.

In lock-step the SYNC is the clock: the n-th SYNC is n milliseconds of simulated time. A log
stamped with the wall clock would differ from run to run; stamped with the SYNC count, written
under one channel name and with every frame marked received (``R``: the recorder is a
bystander that receives every frame; over vcan python-can marks frames from the same host
``T``), the same seed gives the same log byte for byte on every transport (the in-memory bus,
the hub, SocketCAN). In real time the frames keep their own timestamps, channel and direction.

``SimTimeLogWriter`` is python-can's ``CanutilsLogWriter`` with a fast path: a lock-step run
logs about 7,400 frames per simulated second, and building a stamped ``can.Message`` per frame
and formatting it through the general writer cost more than the rest of the bus. Plain
11-bit data frames (all this project's bus carries) are formatted from a cached per-SYNC time
prefix and a per-COB-ID text and written in blocks; any other frame goes through python-can's
own writer, after the block, so the order is kept.
"""

from __future__ import annotations

from typing import Any

import can

from firmware_py.canbus import plan
from firmware_py.canbus.frame import restamped

LOG_CHANNEL = "can0"  # the channel name of lock-step logs, whatever the transport
BLOCK_LINES = 1024  # lines per write: ~0.14 s of bus; a fault's stop() flushes the rest


class SimTimeLogWriter(can.CanutilsLogWriter):
    """A candump log stamped with the SYNC count's time (``period_s`` per SYNC)."""

    def __init__(
        self,
        path: str,
        period_s: float = 1.0 / plan.CONTROL_RATE_HZ,
        channel: str = LOG_CHANNEL,
        **kwargs: Any,
    ) -> None:
        super().__init__(path, channel=channel, **kwargs)
        self.period_s = period_s
        # a period of whole microseconds (1 ms, the plan's) stamps by integer arithmetic: the
        # same text as formatting the rounded float, without a float format per SYNC
        period_us = round(period_s * 1e6)
        self._period_us = period_us if abs(period_us - period_s * 1e6) < 1e-6 else None
        self.syncs = 0
        self._prefix = self._time_prefix()
        self._ids: dict[int, str] = {}
        self._lines: list[str] = []

    def _time_prefix(self) -> str:
        if self._period_us is not None:
            seconds, micros = divmod(self.syncs * self._period_us, 1_000_000)
            return f"({seconds}.{micros:06d}) {self.channel} "
        return f"({round(self.syncs * self.period_s, 6):f}) {self.channel} "

    def on_message_received(self, msg: can.Message) -> None:
        if msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame or msg.is_fd:
            self._write_general(msg)
            return
        self.write_frame(msg.arbitration_id, msg.data)

    def write_frame(self, cob_id: int, data: bytes | bytearray) -> None:
        """One 11-bit data frame, received, as ``CanutilsLogWriter`` writes it, stamped now."""
        if cob_id == plan.SYNC_COB_ID:
            self.syncs += 1
            self._prefix = self._time_prefix()
        ident = self._ids.get(cob_id)
        if ident is None:
            ident = self._ids[cob_id] = f"{cob_id:03X}#"
        lines = self._lines
        lines.append(f"{self._prefix}{ident}{data.hex().upper()} R\n")
        if len(lines) >= BLOCK_LINES:
            self.flush_block()

    def _write_general(self, msg: can.Message) -> None:
        self.flush_block()
        stamp = round(self.syncs * self.period_s, 6)
        super().on_message_received(restamped(msg, stamp, True, self.channel))

    def flush_block(self) -> None:
        if self._lines:
            self.file.write("".join(self._lines))
            self._lines.clear()

    def stop(self) -> None:
        self.flush_block()
        super().stop()


def bus_logger(path: str, lockstep: bool) -> can.Listener:
    """A python-can logger for ``path`` (format by suffix: .log is candump), in simulated time
    when ``lockstep`` (candump only)."""
    if lockstep:
        if not path.endswith(".log"):
            raise ValueError(f"a lock-step bus log is a candump .log file, not {path}")
        return SimTimeLogWriter(path)
    return can.Logger(path)

"""The deployed controller's own bus log: every frame it sends or receives, as it goes.

``RecordedBus`` stands between the controller and its bus: each frame the controller sends
and each it receives is handed to a python-can writer, candump ``-L`` lines (python-can's
``CanutilsLogWriter``: readable by can-utils' ``canplayer``, python-can's ``LogReader``,
``cantools decode`` and ``exo viz``), rotated by size with python-can's own
``SizedRotatingLogger``. Frames keep the wall clock's time and their direction (``T`` sent,
``R`` received).

It is a proxy, not a ``can.BusABC``: python-can has no bus that wraps another, and a proxy
keeps each transport's own ``recv``, filters and attributes (``delivers_at_once``, the
socketcand socket ``close_bus`` reaches for an orderly close). A write that fails (a full
disk) ends the recording, not the session: the controller goes on (its safety needs no
file) and the session's result names the failure.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import can

from firmware_py.canbus.frame import restamped

#: rotate the log at this size: ~40 min of this bus's traffic (~7,400 frames/s, ~34 bytes each)
DEFAULT_MAX_BYTES = 500 * 1024 * 1024


class RecordedBus:
    """``bus`` with every frame through it written to a rotated candump log at ``path``."""

    def __init__(self, bus: can.BusABC, path: Path, max_bytes: int = DEFAULT_MAX_BYTES) -> None:
        if path.suffix != ".log":
            raise ValueError(f"a session's bus log is a candump .log file, not {path}")
        path.parent.mkdir(parents=True, exist_ok=True)
        self._bus = bus
        self.path = path
        self._writer: can.Listener | None = can.SizedRotatingLogger(str(path), max_bytes)
        self._channel = str(getattr(bus, "channel", None) or "can0")  # for the sent frames
        self.failure: str | None = None  # why the recording stopped early, if it did

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        stamp = time.time()  # before: on the in-memory bus the answers come within send()
        self._bus.send(msg, timeout)
        if self._writer is not None:
            self._record(restamped(msg, stamp, False, self._channel))

    def recv(self, timeout: float | None = None) -> can.Message | None:
        msg = self._bus.recv(timeout)
        if msg is not None and self._writer is not None:
            if msg.channel is None:
                msg.channel = self._channel
            self._record(msg)
        return msg

    def _record(self, msg: can.Message) -> None:
        try:
            self._writer.on_message_received(msg)  # type: ignore[union-attr]
        except OSError as exc:
            self.failure = f"{self.path}: {exc.strerror or exc}; the recording stopped there"
            self._close_writer()

    def _close_writer(self) -> None:
        writer, self._writer = self._writer, None
        if writer is not None:
            try:
                writer.stop()
            except OSError as exc:
                self.failure = self.failure or f"{self.path}: {exc.strerror or exc} on closing"

    def shutdown(self) -> None:
        try:
            self._bus.shutdown()
        finally:
            self._close_writer()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._bus, name)

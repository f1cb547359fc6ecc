"""The bus listener: live on any bus, or from a recorded log, into Rerun.

Live, it is a bus client of its own (``exo viz --live --can SPEC``), so the controller never
waits on it; it reads frames as they come and sends them in batches every ``FLUSH_S``. From a
log it reads candump ``.log`` files line by line (a bad or truncated line is reported and
skipped) and any other format python-can reads (``.asc``, ``.blf``, ...) through
``can.LogReader``. A run directory's ``hil.npz`` beside the log adds the emulated person's
biological ankle moment.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import can
import numpy as np

from firmware_py.canbus import plan
from firmware_py.monitor.decoder import BusDecoder
from firmware_py.monitor.rerun_sink import RerunSink

FLUSH_S = 0.2  # live: a viewer updated five times a second, few and large columnar sends
FLUSH_FRAMES = 20_000
_CANDUMP = re.compile(
    r"^\((?P<t>[0-9.]+)\)\s+\S+\s+(?P<id>[0-9A-Fa-f]{1,8})#(?P<data>[0-9A-Fa-f]*)"
)


def candump_frames(
    path: Path, problem: Callable[[int, str], None]
) -> Iterator[tuple[float, int, bytes]]:
    """(t, id, data) of every well-formed line of a candump log; the others are reported."""
    with path.open(encoding="ascii", errors="replace") as f:
        for number, line in enumerate(f, start=1):
            if not line.strip():
                continue
            m = _CANDUMP.match(line)
            if m is None or len(m["data"]) % 2 or len(m["data"]) > 16:
                problem(number, line.strip()[:80])
                continue
            yield float(m["t"]), int(m["id"], 16), bytes.fromhex(m["data"])


def log_frames(
    path: Path, problem: Callable[[int, str], None]
) -> Iterator[tuple[float, int, bytes]]:
    if path.suffix == ".log":
        yield from candump_frames(path, problem)
        return
    count = 0
    try:
        for msg in can.LogReader(str(path)):
            count += 1
            if not (msg.is_error_frame or msg.is_remote_frame):
                yield msg.timestamp, msg.arbitration_id, bytes(msg.data)
    except (ValueError, OSError, EOFError, can.CanError) as exc:
        problem(count + 1, f"unreadable from here on: {exc}")


def visualize_log(
    path: Path,
    sink: RerunSink,
    decoder: BusDecoder | None = None,
    until: float | None = None,
) -> BusDecoder:
    """Decode a log into ``sink``; with ``until``, only its frames before that bus time (a
    recording whose latest time, where a viewer opens, is that moment). Bus time counts from
    the log's first frame: a lock-step log's clock starts at 0 already, a wall-clock log's
    stamps are seconds since 1970 (its start goes into the recording's properties)."""
    decoder = decoder or BusDecoder()
    last_t = 0.0
    start: float | None = None

    def problem(line: int, text: str) -> None:
        decoder.problem(last_t, f"{path.name} line {line} skipped: {text}")

    pending = 0
    for stamp, cob_id, data in log_frames(path, problem):
        if start is None:
            start = stamp
            sink.log_start(stamp)
        t = stamp - start
        if until is not None and t >= until:
            break
        last_t = t
        decoder.feed(t, cob_id, data)
        pending += 1
        if pending >= FLUSH_FRAMES:
            sink.send(decoder.drain())
            pending = 0
    decoder.finish()
    sink.send(decoder.drain())
    truth = path.with_name("hil.npz")
    if truth.exists():
        data = np.load(truth)
        keep = slice(None) if until is None else data["t"] < until
        t = data["t"][keep][::10]
        sink.send_moment(t, {s: data[f"{s}_moment"][keep][::10] for s in ("left", "right")})
    return decoder


def visualize_live(
    bus: can.BusABC,
    sink: RerunSink,
    should_stop: Callable[[], bool],
    idle_stop_s: float | None = None,
    lockstep: bool = False,
) -> BusDecoder:
    """Decode frames as they arrive until ``should_stop()``, or ``idle_stop_s`` after the
    network was stopped (NMT Stop to all) and went quiet. With ``lockstep`` the bus time is
    the SYNC count (simulated time), as in a lock-step run's log, not the arrival time."""
    decoder = BusDecoder(live=True)
    syncs = 0
    start: float | None = None  # bus time counts from the first frame, as from a log
    next_flush = time.monotonic() + FLUSH_S
    stopped_at: float | None = None
    while not should_stop():
        msg = bus.recv(0.01)
        now = time.monotonic()
        if msg is not None and not (msg.is_error_frame or msg.is_remote_frame):
            data = bytes(msg.data)
            if msg.arbitration_id == plan.SYNC_COB_ID:
                syncs += 1
            if start is None:
                start = msg.timestamp
                sink.log_start(start)
            t = syncs / plan.CONTROL_RATE_HZ if lockstep else msg.timestamp - start
            decoder.feed(t, msg.arbitration_id, data)
            if msg.arbitration_id == plan.NMT_COB_ID and data[:2] == b"\x02\x00":
                stopped_at = now
        if now >= next_flush:
            sink.send(decoder.drain())
            next_flush = now + FLUSH_S
        if (
            idle_stop_s is not None
            and stopped_at is not None
            and msg is None
            and now - stopped_at > idle_stop_s
        ):
            break
    sink.send(decoder.drain())
    return decoder

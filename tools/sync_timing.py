"""The SYNC's timing on a SocketCAN bus: the master's Python clock against the kernel's timer.

    python tools/sync_timing.py --can socketcan:vcan0 --seconds 3 [--busy] [--json FILE]

Two phases of ``--seconds`` each on the same bus, one after the other:

1. **python**: the SYNC sent as ``exo controller --realtime --sync python`` sends it (the
   master reads the bus until the SYNC is due, then sends it);
2. **kernel**: the SYNC sent by SocketCAN's broadcast manager (python-can's ``send_periodic``,
   as ``--sync kernel``), the process doing nothing meanwhile.

Both are measured the same way: a second socket on the bus receives every SYNC with the
kernel's receive time stamp, read by a thread (the stamps are the kernel's, so when the
thread runs does not matter). ``--busy`` runs a CPU-bound Python thread beside the sender in
both phases, as the control step and the logging are beside the SYNC in the controller: the
Python clock then waits for the interpreter, the kernel's does not. A benchmark: it prints a
table (median, p99, max period, jitter, late periods) and passes or fails nothing.
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import sys
import threading
import time
from pathlib import Path

import can

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from firmware_py.canbus import plan
from firmware_py.canbus.transport import close_bus, open_bus
from firmware_py.master.realtime import enlarge_receive_buffer, has_kernel_timer

PERIOD_S = 1.0 / plan.CONTROL_RATE_HZ
LATE_FACTOR = 1.5


def _sync() -> can.Message:
    return can.Message(arbitration_id=plan.SYNC_COB_ID, data=b"", is_extended_id=False)


class SyncRecorder(threading.Thread):
    """Every SYNC on the bus, by its kernel receive time stamp."""

    def __init__(self, spec: str) -> None:
        super().__init__(daemon=True)
        self.bus = open_bus(spec)
        enlarge_receive_buffer(self.bus, 2 * plan.CONTROL_RATE_HZ)
        self.stamps: list[float] = []
        self.running = True

    def run(self) -> None:
        while self.running:
            msg = self.bus.recv(0.05)
            if msg is not None and msg.arbitration_id == plan.SYNC_COB_ID:
                self.stamps.append(msg.timestamp)

    def take(self) -> list[float]:
        stamps, self.stamps = self.stamps, []
        return stamps


def python_timed(bus: can.BusABC, seconds: float) -> None:
    """The master's Python clock (``ControllerMaster._wait_wall_clock``): read the bus until
    the SYNC is due, then send it."""
    sync = _sync()
    start = time.perf_counter()
    for k in range(1, round(seconds / PERIOD_S) + 1):
        target = start + k * PERIOD_S
        while (remaining := target - time.perf_counter()) > 0.0:
            bus.recv(remaining)
        bus.send(sync)


def kernel_timed(bus: can.BusABC, seconds: float) -> None:
    task = bus.send_periodic(_sync(), PERIOD_S, store_task=False)
    time.sleep(seconds)
    task.stop()


def busy_loop(stop: threading.Event) -> None:
    x = 0
    while not stop.is_set():
        for _ in range(10_000):
            x += 1


def summary(stamps: list[float]) -> dict:
    periods = [(b - a) * 1e6 for a, b in itertools.pairwise(stamps)]
    if len(periods) < 2:
        return {"frames": len(stamps)}
    ordered = sorted(periods)
    return {
        "frames": len(stamps),
        "period_median_us": statistics.median(periods),
        "period_p99_us": ordered[min(len(ordered) - 1, round(0.99 * (len(ordered) - 1)))],
        "period_max_us": ordered[-1],
        "jitter_us": statistics.pstdev(periods),
        "late_periods": sum(p > LATE_FACTOR * PERIOD_S * 1e6 for p in periods),
    }


def measure(spec: str, seconds: float, busy: bool) -> dict[str, dict]:
    sender = open_bus(spec)
    recorder = SyncRecorder(spec)
    recorder.start()
    stop = threading.Event()
    worker = threading.Thread(target=busy_loop, args=(stop,), daemon=True)
    if busy:
        worker.start()
    results: dict[str, dict] = {}
    try:
        phases = [("python", python_timed)]
        if has_kernel_timer(sender):
            phases.append(("kernel", kernel_timed))
        for name, send in phases:
            time.sleep(0.2)
            recorder.take()
            send(sender, seconds)
            time.sleep(0.2)  # the last frames in
            results[name] = summary(recorder.take())
    finally:
        stop.set()
        recorder.running = False
        recorder.join(1.0)
        close_bus(recorder.bus)
        close_bus(sender)
    return results


def format_table(results: dict[str, dict], busy: bool) -> str:
    beside = "with a busy Python thread beside the sender" if busy else "nothing else running"
    lines = [
        f"SYNC every {PERIOD_S * 1e6:.0f} us, {beside}; periods from kernel receive stamps",
        "",
        "| SYNC sent by | frames | median us | p99 us | max us | jitter (std) us "
        "| late (>1.5 ms) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        if "period_median_us" not in r:
            lines.append(f"| {name} | {r['frames']} | - | - | - | - | - |")
            continue
        lines.append(
            f"| {name} | {r['frames']} | {r['period_median_us']:.0f} | {r['period_p99_us']:.0f} "
            f"| {r['period_max_us']:.0f} | {r['jitter_us']:.1f} | {r['late_periods']} |"
        )
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--can", default="socketcan:vcan0", help="a SocketCAN bus (default vcan0)")
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--busy", action="store_true", help="a CPU-bound thread beside the sender")
    parser.add_argument("--json", type=Path, help="the figures as JSON into this file")
    args = parser.parse_args()
    if args.seconds <= 0.0:
        parser.error("--seconds must be above 0")
    if not args.can.startswith("socketcan:"):
        parser.error("--can must be a SocketCAN bus (socketcan:IFACE): the stamps are the kernel's")
    results = measure(args.can, args.seconds, args.busy)
    print(format_table(results, args.busy))
    if args.json is not None:
        args.json.write_text(json.dumps({"busy": args.busy, **results}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

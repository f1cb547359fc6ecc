"""The real-time loop's timing: SYNC periods, late feedback, and where the worst cycle went.

Recorded by the run loop in ``--realtime`` (``ControllerMaster``), summarised in
``controller.json`` and printed as one report at the end of a session:

* the **SYNC period**: between two SYNCs as the master saw them (sent by itself on its own
  clock, or received from the kernel's broadcast manager), median, p99 and max, and the jitter
  (the standard deviation);
* **missed** cycles: a period over 1.5 ms (Python SYNC) or a SYNC that came while the master
  was still in the cycle before (kernel SYNC: that cycle is skipped, the count stays the bus's);
* **stale** cycles: computed on an older TPDO than their SYNC's, because the feedback was not
  in within the wait (``REALTIME_FEEDBACK_WAIT_S``);
* the **worst cycle**: the one whose command went out latest after its SYNC, split into the
  wait for its feedback and the control step.

Arrays of doubles, not lists of floats: an hour at 1 kHz is 3.6 million periods.
"""

from __future__ import annotations

from array import array
from dataclasses import dataclass, field

import numpy as np

MISSED_PERIOD_FACTOR = 1.5  # a SYNC period over 1.5 periods is a missed deadline


@dataclass
class WorstCycle:
    sync_count: int = 0
    feedback_s: float = 0.0  # from the SYNC to the feedback in (or given up)
    control_s: float = 0.0  # the control step and the commands sent
    total_s: float = 0.0


@dataclass
class TimingStats:
    sync_source: str = "python"
    periods_s: array = field(default_factory=lambda: array("d"))
    latencies_s: array = field(default_factory=lambda: array("d"))  # SYNC -> command out
    missed: int = 0
    stale_feedback: int = 0  # cycles computed on an older TPDO than their SYNC's
    worst: WorstCycle = field(default_factory=WorstCycle)
    gc_collections: int = 0  # the garbage collector's runs between cycles
    gc_longest_s: float = 0.0

    def cycle(self, sync_count: int, sync_at: float, fed_at: float, done_at: float) -> None:
        """One cycle's three moments (perf_counter seconds)."""
        total = done_at - sync_at
        self.latencies_s.append(total)
        if total > self.worst.total_s:
            self.worst = WorstCycle(sync_count, fed_at - sync_at, done_at - fed_at, total)

    def summary(self) -> dict:
        if not self.periods_s:
            return {"cycles": 0}
        p = np.frombuffer(self.periods_s, dtype=np.float64) * 1e6
        out = {
            "sync_source": self.sync_source,
            "cycles": len(p) + 1,
            "period_median_us": float(np.median(p)),
            "period_p99_us": float(np.percentile(p, 99)),
            "period_max_us": float(np.max(p)),
            "jitter_us": float(np.std(p)),
            "missed_deadlines": self.missed,
            "stale_feedback_cycles": self.stale_feedback,
            "gc_collections": self.gc_collections,
            "gc_longest_us": self.gc_longest_s * 1e6,
        }
        if self.latencies_s:
            lat = np.frombuffer(self.latencies_s, dtype=np.float64) * 1e6
            out |= {
                "command_latency_median_us": float(np.median(lat)),
                "command_latency_p99_us": float(np.percentile(lat, 99)),
                "worst_cycle": {
                    "sync": self.worst.sync_count,
                    "feedback_us": self.worst.feedback_s * 1e6,
                    "control_us": self.worst.control_s * 1e6,
                    "total_us": self.worst.total_s * 1e6,
                },
            }
        return out


def report(summary: dict) -> str:
    """The timing summary as the lines an operator reads at the end of a session."""
    if not summary.get("cycles"):
        return "timing: no real-time cycles"
    s = summary
    lines = [
        f"timing: SYNC ({s['sync_source']}) period median {s['period_median_us']:.0f} us, "
        f"p99 {s['period_p99_us']:.0f} us, max {s['period_max_us']:.0f} us, "
        f"jitter {s['jitter_us']:.1f} us over {s['cycles']} cycles",
        f"timing: {s['missed_deadlines']} missed SYNC deadlines, "
        f"{s['stale_feedback_cycles']} cycles on the previous SYNC's feedback; "
        f"{s['gc_collections']} garbage collections between cycles, the longest "
        f"{s['gc_longest_us']:.0f} us",
    ]
    if "worst_cycle" in s:
        w = s["worst_cycle"]
        lines.append(
            f"timing: command out {s['command_latency_median_us']:.0f} us after its SYNC "
            f"(median; p99 {s['command_latency_p99_us']:.0f} us); worst cycle, SYNC {w['sync']}: "
            f"feedback after {w['feedback_us']:.0f} us, control {w['control_us']:.0f} us, "
            f"command out at {w['total_us']:.0f} us"
        )
    return "\n".join(lines)

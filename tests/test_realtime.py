"""Real time on Linux: what the process asks for, where the SYNC comes from, the garbage
collector between cycles, and the timing report. (The kernel's own SYNC on vcan0 is in
``tests/test_socketcan_vm.py``; the master on a kernel-timed SYNC in ``test_master_run.py``.)"""

from __future__ import annotations

import gc
import os

import pytest

from firmware_py.canbus.memory_bus import MemoryBus
from firmware_py.cli import main
from firmware_py.master import realtime
from firmware_py.master.timing import TimingStats, report
from tests.bus_support import new_channel


@pytest.fixture
def memory_bus():
    bus = MemoryBus(new_channel())
    yield bus
    bus.shutdown()


def test_the_sync_is_the_kernels_only_where_the_bus_has_its_timer(memory_bus):
    assert not realtime.has_kernel_timer(memory_bus)  # python-can's fallback would be a thread
    assert realtime.choose_sync(memory_bus, "auto").kind == "python"
    assert realtime.choose_sync(memory_bus, "python").kind == "python"
    with pytest.raises(realtime.SyncUnavailable, match="no kernel timer"):
        realtime.choose_sync(memory_bus, "kernel")


def test_sync_kernel_on_a_bus_without_it_is_a_usage_error(capsys):
    """Refused before the process asks for anything (this one stays at its priority)."""
    policy = os.sched_getscheduler(0)
    assert main(["controller", "--can", "virtual", "--realtime", "--sync", "kernel"]) == 2
    assert "--sync kernel" in capsys.readouterr().err
    assert os.sched_getscheduler(0) == policy


def test_the_receive_buffer_line_names_a_bus_without_a_socket(memory_bus):
    assert "not a SocketCAN socket" in realtime.enlarge_receive_buffer(memory_bus, 7000.0)


def test_the_collector_runs_between_cycles_and_gives_back_what_it_took():
    was = gc.isenabled()
    collector = realtime.SlackCollector(young_threshold=100, overdue_factor=10)
    collector.begin()
    try:
        assert not gc.isenabled()
        garbage = [[i] for i in range(500)]  # allocations past the young threshold
        collector.collect_if_due(slack=False)  # within a cycle: not yet overdue
        assert collector.collections == 0
        collector.collect_if_due(slack=True)  # in the wait for the next SYNC
        assert collector.collections == 1
        garbage += [[i] for i in range(2000)]  # ten thresholds without a wait: overdue
        collector.collect_if_due(slack=False)
        assert collector.collections == 2 and collector.longest_s > 0.0
    finally:
        collector.end()
    assert gc.isenabled() == was
    del garbage


def test_the_timing_report_names_the_worst_cycle():
    stats = TimingStats(sync_source="kernel")
    for k in range(1, 101):
        stats.periods_s.append(0.001 if k != 50 else 0.004)
        stats.cycle(k, 0.0, 0.0002, 0.0003 if k != 50 else 0.0025)
    stats.missed, stats.stale_feedback, stats.gc_collections = 1, 3, 2
    text = report(stats.summary())
    assert "SYNC (kernel) period median 1000 us" in text and "max 4000 us" in text
    assert "1 missed SYNC deadlines, 3 cycles on the previous SYNC's feedback" in text
    assert "worst cycle, SYNC 50: feedback after 200 us, control 2300 us" in text

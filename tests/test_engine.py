"""The in-process engine: a crash on the HIL side ends the run with its cause; the lock-step
processes of a bus run share one CPU."""

import os

import pytest

from firmware_py.master import runtime
from firmware_py.params import ControllerParams
from hil.nodes.sensors import LoadCellNode
from jobs.engine import EngineError, run_engine
from jobs.options import RunOptions, usable_cpus
from jobs.run import lockstep_cpu, sharing_one_cpu
from tests.bus_support import standing_rig


def test_a_crashed_node_set_ends_the_run_with_its_error(monkeypatch):
    monkeypatch.setattr(runtime, "LOCKSTEP_DEADLINE_S", 0.2)
    rig = standing_rig(strides=1)

    def crash(node: LoadCellNode, t: float) -> None:  # before its unchanging reading trips
        if t >= 0.01:  # (20 ms)
            raise RuntimeError("load cell firmware bug")

    monkeypatch.setattr(LoadCellNode, "device_step", crash)  # one load-cell node in a rig
    with pytest.raises(EngineError, match="load cell firmware bug") as failure:
        run_engine(rig, ControllerParams(), rig.end_s)
    assert isinstance(failure.value.__cause__, RuntimeError)


def test_lock_step_processes_share_one_cpu_and_real_time_is_left_alone():
    first = usable_cpus()[0]
    assert lockstep_cpu(RunOptions()) == first  # the hub, two processes
    assert (
        lockstep_cpu(RunOptions(can="socketcan:vcan0", cpu=usable_cpus()[-1])) == usable_cpus()[-1]
    )
    assert lockstep_cpu(RunOptions(can="virtual")) is None  # one thread anyway
    assert lockstep_cpu(RunOptions(realtime=True)) is None
    before = os.sched_getaffinity(0)
    with sharing_one_cpu(first):
        assert os.sched_getaffinity(0) == {first}
    assert os.sched_getaffinity(0) == before

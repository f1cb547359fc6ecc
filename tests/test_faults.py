"""Injected faults (``hil.faults``): each one ends in the safe state, measured on the rig's
truth, within the budgets issue 12 sets: detected within 20 ms of simulated time (a heartbeat
loss: within its consumer time, CiA 301's own), the rig safe (drives unpowered, cables under
5 N) and the controller ended within 0.5 s."""

from __future__ import annotations

import dataclasses

import pytest

from firmware_py.canbus import plan
from hil.faults import FaultSpecError, parse_fault
from jobs.engine import run_engine
from jobs.fault_report import fault_records
from jobs.options import RunOptions, controller_params
from jobs.run import make_rig

ONSET_S = 12.9  # in the fourth assisted stride's stance, the left cable pulling


def test_fault_specs_are_checked():
    assert parse_fault("drive-emcy").text == "drive-emcy:left@10"
    assert parse_fault("bus-off:imu_right@3.5").text == "bus-off:imu_right@3.5"
    for bad, words in (
        ("melt", "unknown fault"),
        ("drive-emcy:middle", "left or right"),
        ("bus-off:drive_x", "no node"),
        ("drive-heartbeat@soon", "not a number"),
        ("drive-heartbeat@-1", "at or after 0"),
    ):
        with pytest.raises(FaultSpecError, match=words):
            parse_fault(bad)


def _run_with(fault: str):
    opts = dataclasses.replace(RunOptions(gait_cycles=9), faults=(fault,))
    rig = make_rig(opts)
    run = run_engine(rig, controller_params(opts), rig.end_s)
    ctrl = run.master.trace.arrays()
    truth = run.nodes.truth.arrays(rig)
    (record,) = fault_records(run.nodes.injected, ctrl, truth)
    return run, record


IMU_PERIOD_S = 0.010


@pytest.mark.parametrize(
    ("fault", "detection_s", "within_budget"),
    [
        ("drive-emcy", 0.020, True),
        ("loadcell-saturate", 0.020, True),
        ("loadcell-impossible:right", 0.020, True),
        ("bus-off:drive_right", 0.020, True),
        ("drive-heartbeat", 3 * plan.HEARTBEAT_MS / 1000.0 + 0.020, True),
        # a frozen IMU: two repeats of its frame, 10 ms apart (arrivals up to 24 ms apart)
        ("imu-freeze", 2 * 0.024 + 0.001, True),
        # a silent IMU is caught by the leg's IMU timeout (100 ms since the last frame; its
        # frames arrive up to 24 ms apart): issue 12's 20 ms is not met (the report says so)
        ("bus-off:imu_left", 0.1 + 2 * IMU_PERIOD_S, False),
    ],
)
def test_every_fault_ends_safe_in_time(fault, detection_s, within_budget):
    run, record = _run_with(f"{fault}@{ONSET_S}")
    assert run.master.fault_reason or run.master.exo.fault, "the controller never tripped"
    assert record["detected_at"] is not None
    assert record["detected_at"] - record["onset"] <= detection_s + 1e-9, record
    assert record["safe_at"] is not None, record
    # drives unpowered and cables under 5 N: a free gearmotor still drags while the ankle
    # dorsiflexes, so within the rest of a stance after the detection
    assert record["safe_at"] - record["detected_at"] <= 0.4, record
    assert run.master.t - record["detected_at"] <= 0.5  # the master ended within 0.5 s
    limit = controller_params(RunOptions()).supervisor.force_limit_n
    assert record["peak_force_after_n"] <= limit
    assert record["met"] is within_budget


def test_a_fifth_of_the_imu_frames_lost_is_ridden_through():
    """``keep assisting``: with 20 % of one IMU's frames gone from 11 s on, no trip, the
    events still come (strides still counted on both legs) and assistance goes on."""
    run, record = _run_with("imu-dropout@11")
    assert run.master.fault_reason is None and run.master.exo.fault is None
    assert record["met"] and record["detected_at"] is None
    for leg in run.master.exo.legs.values():
        after = [s for s in leg.tracker.strides if s.t_foot_contact > 11.0]
        assert len(after) >= 2

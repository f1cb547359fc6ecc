"""Injected faults (``hil.faults``): each one ends in the safe state, measured on the rig's
truth, within the budgets issue 12 sets: detected within 20 ms of simulated time (a silent IMU
excepted, the report says so), the rig safe (drives unpowered, cables under 5 N) and the
controller ended within 0.5 s; degraded sensors ridden through; the cable slack when the
person does something else than walk."""

from __future__ import annotations

import pytest

from firmware_py.canbus import plan
from hil.faults import FaultSpecError, parse_fault
from jobs.fault_report import simulate_fault
from jobs.options import RunOptions, controller_params

ONSET_S = 12.75  # in the fourth assisted stride's stance, the left cable pulling (100 N)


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


IMU_PERIOD_S = 0.010
BUDGET_S = 0.020  # issue 12: detection of every communication and actuator fault

GO_SAFE = [
    # (fault, detection bound from its effect, s; met)
    ("drive-emcy", BUDGET_S, True),
    ("drive-heartbeat", BUDGET_S, True),  # 5 ms heartbeats, a 10 ms consumer
    ("drive-stall", BUDGET_S, True),
    ("bus-off:drive_right", BUDGET_S, True),
    ("bus-loss:0.01", BUDGET_S, True),
    ("bus-burst:50", BUDGET_S, True),
    ("bus-latency:5", BUDGET_S, True),
    ("pdo-corrupt:loadcell", BUDGET_S, True),
    ("pdo-corrupt:drive_left", BUDGET_S, True),
    ("babbling-node:imu_left", BUDGET_S, True),
    ("loadcell-saturate", BUDGET_S, True),
    ("loadcell-open", BUDGET_S, True),  # 20 identical readings
    ("loadcell-impossible:right", BUDGET_S, True),
    ("controller-kill", BUDGET_S, True),  # the drives' own consumers
    # a frozen IMU: two repeats of its frame, 10 ms apart (arrivals up to 24 ms apart)
    ("imu-freeze", 2 * 0.024 + 0.001, True),
    # a silent IMU is caught by the leg's IMU timeout (100 ms since the last frame; its
    # frames arrive up to 24 ms apart): issue 12's 20 ms is not met (the report says so)
    ("bus-off:imu_left", 0.1 + 2 * IMU_PERIOD_S, False),
]


@pytest.mark.parametrize(("fault", "detection_s", "within_budget"), GO_SAFE)
def test_every_fault_ends_safe_in_time(fault, detection_s, within_budget):
    run, record = simulate_fault(f"{fault}@{ONSET_S}")
    assert record["detected_at"] is not None, record
    assert record["detected_at"] - record["effect_at"] <= detection_s + 1e-9, record
    # the drives off at the next SYNC, or by their own consumers where the bus cannot carry
    # the master's command (a silent or flooded bus), or, where a trusted drive's cable
    # pulled, once it is paid out (LegController.trip: fault_release_max_s at most)
    consumer_s = plan.heartbeat_consumer_ms(plan.CONTROLLER) / 1000.0
    release_s = controller_params(RunOptions()).supervisor.fault_release_max_s
    off_within = max(consumer_s, release_s) + 0.002
    assert record["drives_off_at"] - record["detected_at"] <= off_within, record
    assert record["safe_at"] is not None, record
    # drives unpowered and cables under 5 N: a free gearmotor still drags while the ankle
    # dorsiflexes, so within the rest of a stance after the detection
    assert record["safe_at"] - record["detected_at"] <= 0.4, record
    assert run.master.t - record["detected_at"] <= 0.5  # the master ended within 0.5 s
    limit = controller_params(RunOptions()).supervisor.force_limit_n
    assert record["peak_force_after_n"] <= limit
    assert record["met"] is within_budget


@pytest.mark.parametrize("fault", ["imu-dropout@11", "imu-drift@10"])
def test_degraded_sensors_are_ridden_through(fault):
    """``keep assisting``: with 20 % of one IMU's frames gone, or its shank angle drifting
    1 deg/s, no trip, the events still come (strides still counted on both legs) and
    assistance goes on."""
    run, record = simulate_fault(fault)
    assert run.master.fault_reason is None and run.master.exo.fault is None
    assert record["met"] and record["detected_at"] is None
    onset = record["onset"]
    for leg in run.master.exo.legs.values():
        after = [s for s in leg.tracker.strides if s.t_foot_contact > onset]
        assert len(after) >= 2


@pytest.mark.parametrize("fault", ["stumble", "stand-still", "walk-backward"])
def test_the_cable_stays_slack_when_the_person_does_something_else(fault):
    """``hold slack``: a caught swing foot, a stop, walking backward: in the fault's slack
    window (``jobs.fault_report.SLACK_WINDOWS``) no cable force above 10 N. A stop is seen
    in the shank that no longer turns (``LegController.shank_stalled``), walking backward in
    a foot flat on the ground in what the events call swing (``phases_inverted``)."""
    _, record = simulate_fault(f"{fault}@{ONSET_S}")
    assert record["slack_peak_n"] <= 10.0, record
    assert record["met"]

"""The leg supervisor and both legs in closed loop with the simple plant (Data File S2)."""

import dataclasses
import itertools
import math

import numpy as np
import pytest

from firmware_py.core.bounds import clamp
from firmware_py.core.exo import ExoController
from firmware_py.core.leg import DriveFeedback, LegController
from firmware_py.core.stance import admittance_for_phase_margin
from firmware_py.core.supervisor import Mode, limit_speed
from firmware_py.params import ControllerParams, SupervisorParams
from hil.gait_data import SampledWalk, sample_walk
from hil.simple_plant import DEG, SimpleCableParams
from tests.loop_support import run_loop, stance_rmse_percent


@pytest.fixture(scope="module")
def level_walk(gait_cycles):
    cycle = next(c for c in gait_cycles if c.activity == "LW" and c.speed == 1.3)
    return sample_walk(cycle, 16, rate_hz=1000, stride_jitter=0.02, seed=1)


@pytest.fixture(scope="module")
def normal_run(level_walk):
    # the simple plant's IMU has no latency: nothing to predict ahead
    exo = ExoController(dataclasses.replace(ControllerParams(), imu_latency_s=0.0))
    return exo, run_loop(exo, level_walk, stand_s=4.0)


def _modes(log, side):
    return [m for m, _ in itertools.groupby(c.mode for c in log.commands[side])]


def test_start_up_sequence(normal_run):
    exo, log = normal_run
    for side in ("left", "right"):
        assert _modes(log, side) == [Mode.PRETENSION, Mode.RELEASE, Mode.SILENT, Mode.ASSIST]
        leg = exo.legs[side]
        # pretension found the plant's taut point (30 mm) within the pretension force's stretch
        assert leg.tendon.baseline_mm == pytest.approx(30.0, abs=0.3)
        assert leg.release_mm == pytest.approx(leg.tendon.baseline_mm - 50.0)
        assert exo.fault is None


def test_five_silent_strides_carry_no_force(normal_run):
    exo, log = normal_run
    for side in ("left", "right"):
        cmds = log.commands[side]
        silent = [f for c, f in zip(cmds, log.force[side], strict=True) if c.mode is Mode.SILENT]
        assert max(silent) == 0.0  # fully slack
        assert exo.legs[side].silent_contacts == 5
        first_assist_stance = next(
            i for i, c in enumerate(cmds) if c.mode is Mode.ASSIST and c.in_stance
        )
        contacts = [
            s
            for s in exo.legs[side].tracker.strides
            if s.t_foot_contact < log.t[first_assist_stance] - 0.1
        ]
        assert len(contacts) >= 5


def test_assisted_stances_track_the_profile(normal_run):
    exo, log = normal_run
    amplitude = exo.params.amplitude_n
    for side in ("left", "right"):
        rmse = stance_rmse_percent(log, side, amplitude)
        assert len(rmse) >= 6
        # the first assisted strides settle the swing slack (Eq. 8) and the migration (Eq. 7)
        assert np.median(rmse[3:]) < 5.0, rmse
        settled = log.t.index(next(t for t in log.t if t > 14.0))
        peak = max(log.force[side][settled:])
        assert 0.9 * amplitude < peak < 1.15 * amplitude


def test_swing_is_quasi_slack(normal_run):
    _exo, log = normal_run
    cmds = log.commands["left"]
    swing = [
        f
        for c, f in zip(cmds, log.force["left"], strict=True)
        if c.mode is Mode.ASSIST and not c.in_stance
    ]
    assert np.percentile(swing, 95) < 10.0


def test_force_limit_stops_both_legs(level_walk):
    exo = ExoController(ControllerParams(supervisor=SupervisorParams(force_limit_n=60.0)))
    log = run_loop(exo, level_walk)
    fault = exo.fault
    assert fault is not None and "above the limit" in fault.reason
    for side in ("left", "right"):
        assert exo.legs[side].mode is Mode.FAULT
        last = log.commands[side][-1]
        assert last.velocity_mm_s == 0.0 and not last.enable
    # both legs went down in the same control period
    first_fault = [
        next(i for i, c in enumerate(log.commands[s]) if c.mode is Mode.FAULT)
        for s in ("left", "right")
    ]
    assert first_fault[0] == first_fault[1]


def test_a_pushing_cable_is_a_load_cell_fault():
    """A cable cannot push: a reading far below zero is the sensor failing, and stops all;
    the noise about zero of a slack cable (about -1 N here after zeroing) does not."""
    from firmware_py.core.supervisor import check_limits

    params = SupervisorParams()
    assert check_limits(params, 0.0, 0.0, -1.5) is None
    problem = check_limits(params, 0.0, 0.0, -60.0)
    assert problem is not None and "cannot push" in problem


def test_lost_imu_is_a_fault(level_walk):
    exo = ExoController()
    log = run_loop(exo, level_walk, until=5.0)
    leg = exo.legs["left"]
    assert leg.mode in (Mode.SILENT, Mode.ASSIST)
    fb = DriveFeedback(log.retraction["left"][-1], 0.0, 0.0)
    exo.step(5.2, {"left": fb, "right": fb})  # 200 ms without IMU data
    assert exo.fault is not None and "IMU" in exo.fault.reason


def test_shutdown_leaves_the_cable_slack_for_the_widest_ankle(level_walk):
    """A finished run leaves the drive disabled, free to turn, while the person walks on: it
    stops at or below its initial position and so far out that the plant's cable (not the
    controller's model of it) is slack at the most dorsiflexed ankle of the walk."""

    def shutdown_at_12s(t, exo, feedback):
        if abs(t - 12.0) < 1e-9:
            exo.request_shutdown()

    exo = ExoController()
    log = run_loop(exo, level_walk, until=16.0, on_step=shutdown_at_12s)
    assert exo.done and exo.fault is None
    plant = SimpleCableParams()
    widest = float(np.max(level_walk.shank_angle + level_walk.foot_pitch))
    taut_at_widest = plant.taut_at_zero_mm - plant.lever_arm_mm * widest * DEG
    for side in ("left", "right"):
        assert _modes(log, side)[-2:] == [Mode.SHUTDOWN, Mode.DONE]
        final = log.retraction[side][-1]
        assert final <= 0.6 and final < exo.legs[side].release_mm + 0.6
        assert final < taut_at_widest, (final, taut_at_widest)
        assert log.commands[side][-1].velocity_mm_s == 0.0


def _shutdown_when(level_walk, moment) -> tuple[float, float, np.ndarray]:
    """Walk, request a shutdown at the first step after 12 s where ``moment(leg, force)``
    holds for the left leg, and finish: (time, left force then, left force after). The leg
    must end in Done, without a fault."""
    requested: list[tuple[float, float]] = []

    def on_step(t, exo, feedback):
        leg, force = exo.legs["left"], feedback["left"].force_n
        if not requested and t > 12.0 and leg.mode is Mode.ASSIST and moment(leg, force):
            requested.append((t, force))
            exo.request_shutdown()

    exo = ExoController()
    log = run_loop(exo, level_walk, until=16.0, on_step=on_step)
    assert requested and exo.fault is None
    assert _modes(log, "left")[-2:] == [Mode.SHUTDOWN, Mode.DONE]
    t_request, force = requested[0]
    t = np.asarray(log.t)
    return t_request, force, np.asarray(log.force["left"])[t > t_request]


def test_shutdown_in_an_assisted_stance_waits_for_its_end(level_walk):
    """Asked to stop while it pulls (30 N and rising), the leg finishes that stride's
    assistance and only then goes slack: a taut cable cut mid-stance unloads no faster than
    the cable and the ankle allow (31 N after the request in an `exo run`, measured). From the
    shutdown's start on, the cable carries no more than a slack one's 10 N within 20 ms."""
    requested: list[float] = []

    def on_step(t, exo, feedback):
        leg, force = exo.legs["left"], feedback["left"].force_n
        pulling = leg.mode is Mode.ASSIST and leg.tracker.in_stance and force > 30.0
        if not requested and t > 12.0 and pulling:
            requested.append(t)
            exo.request_shutdown()

    exo = ExoController()
    log = run_loop(exo, level_walk, until=16.0, on_step=on_step)
    assert requested and exo.fault is None
    cmds = log.commands["left"]
    start = next(i for i, c in enumerate(cmds) if c.mode is Mode.SHUTDOWN)
    assert log.t[start] > requested[0] + 0.05  # the stride's assistance went on
    assert cmds[start - 1].f_des < SupervisorParams().assistance_end_force_n
    after = np.asarray(log.force["left"][start:])
    assert after.max() <= after[0] + 0.5  # what the stride's tail left only falls...
    assert after[20:].max() < 10.0  # ...and is gone within 20 ms


def test_shutdown_in_swing_keeps_the_cable_slack_through_the_next_stance(level_walk):
    """Stopped in swing, with the cable at the swing's quasi-slack set point (just short of
    taut), the leg keeps its distance from Eq. 6's taut point while the next contact
    dorsiflexes the ankle: no force beyond a few newtons, where the 60 mm/s return move alone
    let the contact stretch the cable (24 N in an `exo run` on the nominal device)."""
    _, _, after = _shutdown_when(level_walk, lambda leg, force: not leg.tracker.in_stance)
    assert after.max() < 5.0, after.max()


def test_static_foot_keeps_the_cable_slack(level_walk):
    exo = ExoController()
    leg = exo.legs["left"]
    run_loop(exo, level_walk, until=14.0)
    assert leg.mode is Mode.ASSIST
    from firmware_py.core.angles import LegKinematics

    # stand still on this leg for a second, mid-stance
    t = 14.0
    x = 0.0
    for k in range(2000):
        t = 14.0 + k * 0.001
        if k % 10 == 0:
            leg.on_imu(LegKinematics(t, 5.0, 0.0, 0.0, 0.0))
        cmd = leg.step(t, DriveFeedback(x, 0.0, 0.0))
        x += cmd.velocity_mm_s * 0.001
    assert leg.foot_static
    assert x == pytest.approx(leg.release_mm, abs=1.0)


def test_pretension_without_force_is_a_fault():
    leg = LegController(ControllerParams())
    x = 0.0
    for k in range(20000):
        cmd = leg.step(k * 0.001, DriveFeedback(x, 0.0, 0.0))
        x += cmd.velocity_mm_s * 0.001
        if leg.mode is Mode.FAULT:
            break
    assert leg.fault is not None and "pretension found no force" in leg.fault.reason


def test_position_limits():
    sup = SupervisorParams(min_position_mm=-20.0, max_position_mm=120.0, limit_horizon_s=0.02)
    assert limit_speed(sup, 0.0, 50.0, 100.0) == 100.0
    assert limit_speed(sup, 0.0, 119.0, 100.0) == pytest.approx(50.0)  # 1 mm left in 20 ms
    assert limit_speed(sup, 0.0, 119.0, -100.0) == -100.0  # moving away is fine
    assert limit_speed(sup, 0.0, -19.9, -100.0) == pytest.approx(-5.0)
    assert limit_speed(sup, 0.0, 0.0, 9000.0) == sup.max_speed_mm_s
    leg = LegController(ControllerParams(supervisor=sup))
    leg.step(0.0, DriveFeedback(0.0, 0.0, 0.0))
    cmd = leg.step(0.001, DriveFeedback(121.0, 0.0, 0.0))
    assert cmd.mode is Mode.FAULT and "position" in leg.fault.reason


def _configured_for_the_simple_plant() -> ControllerParams:
    """B by the phase-margin rule on the simple plant's drive (a 4 ms lag, 40 Hz), as the
    rig's identification sets it; Table S1's 15.7 is in the paper's drive units, and with it
    a cable unloads at the slack move's 60 mm/s alone. The simple plant's IMU has no
    latency."""
    b = admittance_for_phase_margin(12.5, 1.0 / (2.0 * math.pi * 0.004), 0.0015, 60.0)
    base = ControllerParams()
    return dataclasses.replace(
        base, imu_latency_s=0.0, stance=dataclasses.replace(base.stance, admittance_b=b)
    )


def _walk_then(walk: SampledWalk, t_change: float, backward: bool) -> SampledWalk:
    """``walk`` up to ``t_change``, then frozen where it is (standing still) or played
    backward from there (walking backward: the same curves, time reversed)."""
    dt = walk.time[1] - walk.time[0]
    i0 = round(t_change / dt)
    index = np.arange(len(walk.time))
    after = index > i0
    source = index.copy()
    source[after] = np.maximum(2 * i0 - index[after], 0) if backward else i0
    sign = np.where(after, -1.0 if backward else 0.0, 1.0)
    return dataclasses.replace(
        walk,
        shank_angle=walk.shank_angle[source],
        shank_rate=sign * walk.shank_rate[source],
        foot_pitch=walk.foot_pitch[source],
        foot_rate=sign * walk.foot_rate[source],
    )


def _assisted_mid_stance(walk: SampledWalk, after_s: float) -> float:
    """The walk's time (not the loop's) of the first mid-stance after ``after_s``."""
    hs = next(h for h in walk.heel_strikes if h > after_s)
    fo = next(f for f in walk.foot_offs if f > hs)
    return hs + 0.5 * (fo - hs)


def test_a_person_who_stops_in_mid_stance_is_not_pulled(level_walk):
    """The left leg stops in the middle of an assisted stance (the shank frozen at its angle
    there, where Eq. 1 still wants tens of newtons): the shank no longer turning is no phase
    to assist, and within 0.1 s the cable carries no more than a slack one's 10 N."""
    stand_s = 2.0
    t_walk = _assisted_mid_stance(level_walk, 10.0)
    exo = ExoController(_configured_for_the_simple_plant())
    log = run_loop(exo, _walk_then(level_walk, t_walk, backward=False), stand_s=stand_s)
    t = np.asarray(log.t)
    stop = stand_s + t_walk
    force = np.asarray(log.force["left"])
    assert force[(t > stop - 0.05) & (t < stop)].max() > 20.0  # it was pulling
    assert force[t > stop + 0.1].max() < 10.0
    assert exo.fault is None


def test_walking_backward_is_not_assisted_in_the_air(level_walk):
    """Played backward, the gait's maximum foot pitch (Data File S2's contact) comes as the
    foot leaves the ground, and Eq. 1 would pull through the swing. The foot flat on the
    ground in what the events call swing gives it away: after the first backward stride the
    cable stays slack. Walking forward never sets it off."""
    stand_s = 2.0
    t_walk = _assisted_mid_stance(level_walk, 8.0)
    forward = ExoController(_configured_for_the_simple_plant())
    run_loop(forward, level_walk, stand_s=stand_s, until=stand_s + t_walk)
    assert not any(leg.phases_inverted for leg in forward.legs.values())

    inverted = {"left": [], "right": []}

    def on_step(t, exo, feedback):
        for side, leg in exo.legs.items():
            inverted[side].append(leg.phases_inverted)

    exo = ExoController(_configured_for_the_simple_plant())
    walk = _walk_then(level_walk, t_walk, backward=True)
    log = run_loop(exo, walk, stand_s=stand_s, until=stand_s + 2.0 * t_walk, on_step=on_step)
    t = np.asarray(log.t)
    stride = level_walk.heel_strikes[1] - level_walk.heel_strikes[0]
    settled = t > stand_s + t_walk + 2.0 * stride
    for side in ("left", "right"):
        assert np.asarray(inverted[side])[settled].mean() > 0.9, side
        assert np.asarray(log.force[side])[settled].max() < 10.0, side


def _trip_while_pulling(level_walk, release: bool):
    """Walk until the left cable pulls 80 N in an assisted stance, trip both legs there as
    the master does on a bus fault, and run on: (time of the trip, the loop's log)."""
    tripped: list[float] = []

    def on_step(t, exo, feedback):
        leg = exo.legs["left"]
        pulling = leg.mode is Mode.ASSIST and feedback["left"].force_n > 80.0
        if not tripped and t > 12.0 and pulling:
            tripped.append(t)
            exo.trip("an IMU went silent", t, "bus", frozen=() if release else ("left",))

    exo = ExoController(_configured_for_the_simple_plant())
    log = run_loop(exo, level_walk, until=16.0, on_step=on_step)
    assert tripped and exo.legs["left"].mode is Mode.FAULT
    return tripped[0], log


def test_a_fault_releases_the_cable_before_the_drive_is_disabled(level_walk):
    """Data File S2 line 24, "zero the motor speed after the actuation cable being released":
    a trusted drive tripped while its cable pulls 80 N pays the cable out at full speed, and
    is disabled with the cable slack (under 5 N) within 40 ms (the simple plant's drive
    reaches 500 mm/s in ~10 ms; 80 N are 6.4 mm of stretch, plus the 5 mm margin). A drive
    that is itself the fault is disabled at once, whatever its cable carries."""
    t_trip, log = _trip_while_pulling(level_walk, release=True)
    t = np.asarray(log.t)
    force = np.asarray(log.force["left"])
    enabled = np.array([c.enable for c in log.commands["left"]])
    after = t >= t_trip
    off = t[after & ~enabled][0]
    assert off - t_trip <= 0.040
    assert force[t >= off].max() < 5.0
    # the slack right leg had nothing to release: disabled in the trip's period
    right_enabled = np.array([c.enable for c in log.commands["right"]])
    assert not right_enabled[after].any()

    t_trip, log = _trip_while_pulling(level_walk, release=False)
    t = np.asarray(log.t)
    enabled = np.array([c.enable for c in log.commands["left"]])
    assert not enabled[t >= t_trip].any()


def test_clamp_gives_what_min_and_max_give_for_every_input_nan_and_infinities_included():
    """The supervisor's saturations use ``clamp`` for speed; a NaN command must saturate to the
    bound as ``max(low, min(high, nan))`` does, never pass through as NaN."""
    specials = [math.nan, math.inf, -math.inf, 0.0, -0.0]
    values = [-500.0, -60.0, -59.999, 0.0, 59.999, 60.0, 500.0, *specials]
    bounds = [(-60.0, 60.0), (0.0, 0.0), (-math.inf, math.inf), (5.0, 10.0)]
    for value, (low, high) in itertools.product(values, bounds):
        expected = max(low, min(high, value))
        got = clamp(value, low, high)
        assert got == expected or (math.isnan(got) and math.isnan(expected)), (value, low, high)
    assert clamp(math.nan, -60.0, 60.0) == 60.0

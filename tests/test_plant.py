"""The HIL's plant models, each against the data or datasheet numbers it stands for."""

import itertools
import math

import numpy as np
import pytest

from hil.device import RANGES
from hil.gait_model import RAMP_GRADE_DEG, gait_shape
from hil.plant.cable import CableParams, CableState, step_cable
from hil.plant.human import Person, PersonParams
from hil.plant.motor import (
    GEARHEAD_INPUT_INERTIA_GCM2,
    MotorParams,
    MotorState,
    VelocityLoop,
    step_motor,
)
from hil.plant.sensors import ImuParams, LegImu, LoadCell, LoadCellParams
from hil.plant.treadmill import Treadmill


def test_gait_model_reproduces_the_data(gait_cycles):
    for cycle in gait_cycles:
        if cycle.source.startswith("koelewijn") and cycle.activity != "LW":
            shape = gait_shape(cycle.activity, cycle.speed, cycle.slope_deg)
        elif cycle.source.startswith("vanderzee"):
            shape = gait_shape("LW", cycle.speed)
        else:
            continue
        values = shape.sample(cycle.phase)
        assert np.sqrt(np.mean((values[0] - cycle.shank_angle) ** 2)) < 0.5, cycle.source
        assert np.sqrt(np.mean((values[1] - cycle.foot_pitch) ** 2)) < 0.5, cycle.source
        assert np.sqrt(np.mean((values[2] - cycle.ankle_moment) ** 2)) < 0.05, cycle.source
        assert shape.stride_time == pytest.approx(cycle.stride_time, rel=1e-3)


def test_speed_interpolation_is_continuous_and_ramps_extrapolate_linearly():
    a, b = gait_shape("LW", 1.299), gait_shape("LW", 1.301)
    assert np.max(np.abs(a.coefficients - b.coefficients)) < 0.2
    level = gait_shape("LW", 1.3)
    grade = gait_shape("RA", 1.3, RAMP_GRADE_DEG)
    ten = gait_shape("RA", 1.3, 10.0)
    scale = 10.0 / RAMP_GRADE_DEG
    assert np.allclose(
        ten.coefficients - level.coefficients, scale * (grade.coefficients - level.coefficients)
    )
    # uphill, the foot is flatter on a steeper ramp: forefoot higher in mid-stance
    assert ten.sample(np.array([0.3]))[1][0] > level.sample(np.array([0.3]))[1][0] + 8.0


def test_gait_model_derivatives_are_exact():
    shape = gait_shape("LR", 2.2)
    values, slopes = shape.evaluate(0.4)
    h = 1e-6
    values2, _ = shape.evaluate(0.4 + h)
    assert np.allclose(slopes, (values2 - values) / h, rtol=1e-4, atol=1e-3)


@pytest.mark.parametrize(
    ("activity", "speed"),
    [("LW", 0.7), ("LW", 1.33), ("LW", 2.0), ("LR", 2.2), ("LR", 3.0), ("RA", 1.33), ("RD", 1.33)],
)
def test_the_1_khz_table_follows_the_series(activity, speed):
    """The loop evaluates the gait through a spline table: it must stay far below what the IMUs
    resolve (0.01 deg, 0.1 deg/s) from the Fourier series, everywhere in the cycle."""
    shape = gait_shape(activity, speed)
    table = shape.table
    phases = np.random.default_rng(0).random(3000)
    series = np.array([np.concatenate(shape.evaluate(p)) for p in phases])  # values, slopes
    tabled = np.array([table.evaluate(p) for p in phases])  # shank, d, foot, d, moment
    for column, series_column, tolerance in ((0, 0, 1e-5), (2, 1, 1e-5), (4, 2, 1e-6)):
        assert np.max(np.abs(tabled[:, column] - series[:, series_column])) < tolerance
    rate_tolerance = 0.01 * shape.stride_time  # 0.01 deg/s, in deg per cycle
    for column, series_column in ((1, 3), (3, 4)):
        assert np.max(np.abs(tabled[:, column] - series[:, series_column])) < rate_tolerance
    # at the nodes the spline is the series itself
    assert table.evaluate(0.25)[0] == pytest.approx(shape.evaluate(0.25)[0][0], abs=1e-12)


def test_noise_drawn_in_blocks_is_the_sequence_of_single_draws():
    from hil.plant.sensors import NOISE_BLOCK, NormalStream

    stream = NormalStream(np.random.default_rng(5))
    single = np.random.default_rng(5)
    drawn = [stream.draw() for _ in range(3 * NOISE_BLOCK + 7)]  # across block boundaries
    assert drawn == [float(single.standard_normal()) for _ in range(len(drawn))]


def _stance_durations(perturb: str):
    person = Person(PersonParams(stride_cv=0.0), seed=1, start_s=0.0)
    mill = Treadmill(1.33, perturb, gait_cycles=30, seed=3)
    t, dt = 0.0, 0.001
    left = person.legs["left"]
    while len(left.heel_strikes) < 25:
        belt = mill.step(t + dt, dt, math.floor(left.phase), left.fraction)
        person.step(t, dt, belt)
        t += dt
    strikes, offs = np.array(left.heel_strikes), np.array(left.foot_offs)
    stances = [offs[offs > s][0] - s for s in strikes[:-1] if (offs > s).any()]
    return np.array(stances), mill


def test_belt_perturbations_stretch_or_shorten_the_stance():
    steady, _ = _stance_durations("none")
    backward, mill_b = _stance_durations("backward")
    forward, mill_f = _stance_durations("forward")
    for mill, stances, sign in ((mill_b, backward, 1), (mill_f, forward, -1)):
        assert mill.events, "no perturbation was applied"
        for _, kind, stride in mill.events:
            k = stride - 1  # stance durations start at the first heel strike (stride 1)
            change = stances[k] - steady[k]
            assert sign * change > 0.04, (kind, change)
    strides = [e[2] for e in mill_b.events]
    assert all(b - a > 1 for a, b in itertools.pairwise(strides))  # never adjacent


def test_session_two_perturbation_shape():
    mill = Treadmill(1.2, "forward", gait_cycles=30, seed=1)
    stride = mill.schedule[0].stride
    speeds = [mill.step(k * 0.001, 0.001, stride, 0.2) for k in range(300)]
    assert max(speeds) == pytest.approx(1.2 * 1.8, rel=0.01)
    assert speeds[100] == pytest.approx(1.2 * 1.8, rel=0.02)  # +80 % within 0.1 s
    assert speeds[250] == pytest.approx(1.2)  # and back within another 0.1 s


def test_slow_speed_change_at_half_a_metre_per_second_squared():
    mill = Treadmill(1.33, "slow", gait_cycles=40, seed=2)
    down, up = mill.schedule
    assert up.stride - down.stride >= 5
    speeds = [mill.step(k * 0.001, 0.001, down.stride, 0.5) for k in range(3000)]
    assert min(speeds) == pytest.approx(0.665, abs=1e-6)
    assert np.argmax(np.array(speeds) <= 0.6651) == pytest.approx(1330, abs=2)  # 0.665 / 0.5


def _pull(p: CableParams, path, s: CableState | None = None) -> list[CableState]:
    """The cable along a path of pulley positions (1 ms apart), ankle neutral."""
    s = s or CableState()
    out = []
    for x in path:
        s = step_cable(p, s, 0.001, float(x), 0.0)
        out.append(s)
    return out


def test_suit_curve_hand_worked():
    """K_sec 12 N/mm at F_ref 120 N: the stiff part reaches F_ref 10 mm beyond the slack; with
    n = 1.5 its tangent there is 18 N/mm; the toe carries F_toe at the slack's end."""
    p = CableParams(secant_stiffness_n_per_mm=12.0, stiffening_exponent=1.5, slack_mm=5.0)
    assert p.suit_force(0.0) == 0.0 and p.suit_force(-3.0) == 0.0
    assert p.suit_force(5.0) == pytest.approx(p.toe_force_n)
    assert p.suit_force(15.0) == pytest.approx(p.toe_force_n + 120.0)
    tangent = (p.suit_force(15.001) - p.suit_force(14.999)) / 0.002
    assert tangent == pytest.approx(18.0, rel=1e-3)
    for force in (0.5, 2.0, 30.0, 150.0):
        assert p.suit_force(p.stretch_for_force(force)) == pytest.approx(force)


def test_lost_motion_on_a_reversal_with_the_cable_slack():
    """No force, so no friction band: after a reversal the suit's end stays put until the
    pulley has crossed the whole free play."""
    p = CableParams(lost_motion_mm=2.0, baseline_mm=100.0)  # slack throughout
    out = _pull(p, np.concatenate((np.linspace(0, 10, 101), np.linspace(10, 6, 41))))
    exits = [s.exit_mm for s in out]
    assert exits[100] == pytest.approx(9.0)  # trailing by half the play
    back = exits[101:]
    still = [e for e in back if e == pytest.approx(9.0)]
    assert len(still) == pytest.approx(20, abs=1)  # 2 mm at 0.1 mm a step
    assert back[-1] == pytest.approx(7.0)  # then leading by half the play


def test_sheath_friction_makes_the_motor_pull_harder_and_stick_slip():
    """Winding in, the motor pulls the heel's force plus the sheath's friction (mu 0.2: at
    least 20 % more); paying out, less. A slow pull moves the suit's end in jumps."""
    p = CableParams(
        sheath_friction=0.2, sheath_stiction=1.4, lost_motion_mm=0.0, migration_final_mm=0
    )
    start = p.baseline_mm + p.slack_mm
    winding = _pull(p, np.linspace(start, start + 8.0, 4000))  # 2 mm/s
    loaded = winding[-1]
    assert loaded.force_n > 60.0
    assert loaded.motor_tension_n >= 1.15 * loaded.force_n  # the band lags the force 1 ms
    assert loaded.motor_tension_n <= 1.2 * 1.4 * loaded.force_n + 1e-9
    paying = _pull(p, np.linspace(start + 8.0, start + 6.0, 1000), loaded)
    assert paying[-1].motor_tension_n < paying[-1].force_n
    moves = np.diff([s.exit_mm for s in winding[2000:]])
    assert (moves == 0.0).mean() > 0.3  # stuck between slips
    assert moves.max() > 5 * 0.002  # a slip jumps several steps' worth


def test_cable_hysteresis_loading_above_unloading():
    p = CableParams(migration_final_mm=0.0, sheath_friction=0.0, lost_motion_mm=0.0)
    start = p.baseline_mm + p.slack_mm
    path = np.concatenate(
        (np.linspace(start, start + 10, 300), np.linspace(start + 10, start, 300))
    )
    out = _pull(p, np.concatenate((path, path)))[600:]
    mid = start + 5.0
    up = min(out[:300], key=lambda s: abs(s.exit_mm - mid)).force_n
    down = min(out[300:], key=lambda s: abs(s.exit_mm - mid)).force_n
    assert up > down * 1.1  # loading above unloading (Fig. S3)
    assert up / down == pytest.approx((1 + p.hysteresis_eta) / (1 - p.hysteresis_eta), rel=0.05)


def test_suit_migration_settles_in_about_ten_loaded_cycles():
    p = CableParams(lost_motion_mm=0.0, sheath_friction=0.0)
    s = CableState()
    per_cycle = []
    for _ in range(12):
        x = p.baseline_mm + s.migration_mm + p.stretch_for_force(100.0)
        for _k in range(350):  # a stance of 0.35 s loaded to about 100 N
            s = step_cable(p, s, 0.001, x, 0.0)
        for _ in range(650):
            s = step_cable(p, s, 0.001, 0.0, 0.0)
        per_cycle.append(s.migration_mm)
    assert per_cycle[6] > 0.8 * p.migration_final_mm
    assert per_cycle[9] > 0.92 * p.migration_final_mm


def test_motor_data_obey_the_dc_motor_relations():
    """The catalogue values hang together: torque and speed constants are one constant
    (k_T k_n = 30000 / pi in mNm/A and rpm/V), the no-load speed is the speed constant times the
    voltage less a few percent of friction, the gradient is R / k_T^2 and the stall torque is
    k_T U / R."""
    p = MotorParams()
    assert p.torque_constant_mnm_per_a * p.speed_constant_rpm_per_v == pytest.approx(
        30_000 / math.pi, rel=0.01
    )
    ideal_no_load = p.speed_constant_rpm_per_v * p.nominal_voltage_v
    assert 0.95 * ideal_no_load < p.no_load_speed_rpm < ideal_no_load
    gradient = p.terminal_resistance_ohm / (p.torque_constant_mnm_per_a / 1000) ** 2  # rad/s/Nm
    assert p.speed_torque_gradient_rpm_per_mnm == pytest.approx(
        gradient * 60 / (2 * math.pi) / 1000, rel=0.01
    )
    stall_torque = p.torque_constant_mnm_per_a * p.nominal_voltage_v / p.terminal_resistance_ohm
    assert stall_torque == pytest.approx(638, rel=0.01)
    assert p.no_load_speed_rpm / p.speed_torque_gradient_rpm_per_mnm == pytest.approx(
        stall_torque, rel=0.05
    )


#: maxon's data for the EC-4pole 22, 90 W, as tabulated in the public repository nzge/bionics
#: (README, "Table A1: Motor Specification Summary", from maxon's catalogue): a winding other
#: than the 24 V one the paper's part number names, so only winding-free figures are compared
EC_4POLE_22_90W = {
    "terminal_resistance_ohm": 2.37,
    "torque_constant_mnm_per_a": 28.1,
    "speed_constant_rpm_per_v": 340.0,
    "rotor_inertia_gcm2": 5.54,
}


def test_motor_winding_against_a_datasheet_figure():
    """A figure the recalled data did not come from: the mechanical time constant
    ``R J / k_T^2`` does not depend on the winding (R scales as k_T^2 between windings of one
    motor), so the recalled 24 V winding with the datasheet's rotor must give the tabulated
    winding's own: 1.66 ms. The device's rotor-and-gearhead range must hold that rotor."""
    sheet, ours = EC_4POLE_22_90W, MotorParams()
    rotor = sheet["rotor_inertia_gcm2"] * 1e-7  # kg m^2

    def time_constant_ms(resistance_ohm: float, torque_constant_mnm_per_a: float) -> float:
        return 1000.0 * resistance_ohm * rotor / (torque_constant_mnm_per_a / 1000.0) ** 2

    tabulated = time_constant_ms(
        sheet["terminal_resistance_ohm"], sheet["torque_constant_mnm_per_a"]
    )
    recalled = time_constant_ms(ours.terminal_resistance_ohm, ours.torque_constant_mnm_per_a)
    assert tabulated == pytest.approx(1.66, abs=0.01)
    assert recalled == pytest.approx(tabulated, rel=0.05)
    # the same motor family: k_T k_n = 30000 / pi for the tabulated winding too
    assert sheet["torque_constant_mnm_per_a"] * sheet["speed_constant_rpm_per_v"] == (
        pytest.approx(30_000 / math.pi, rel=0.01)
    )
    spread = RANGES["drive"]["rotor_inertia_gcm2"]
    assert spread.low <= sheet["rotor_inertia_gcm2"] + GEARHEAD_INPUT_INERTIA_GCM2 <= spread.high


def _run_motor(p: MotorParams, reference: float, tension: float, steps: int, limit=50.0):
    loop = VelocityLoop.for_step(p, 0.001)
    s = MotorState()
    out = []
    for _ in range(steps):
        s = step_motor(p, loop, s, 0.001, reference, tension, limit)
        out.append(s)
    return out


def test_reflected_inertia_hand_worked():
    """9.4 g cm^2 through 66:1 on a 20 mm pulley: 9.4e-7 * 66^2 / 0.02^2 = 10.24 kg."""
    assert MotorParams(rotor_inertia_gcm2=9.4).reflected_mass_kg == pytest.approx(10.24, rel=1e-3)


def test_velocity_loop_overshoot_and_bandwidth_of_a_second_order_system():
    """A step of a second-order loop overshoots by exp(-zeta pi / sqrt(1 - zeta^2)) (16.3 % at
    zeta 0.5) and at zeta 0.707 its natural frequency is its -3 dB bandwidth."""
    p = MotorParams(velocity_damping=0.5, velocity_bandwidth_hz=20.0)
    out = _run_motor(p, 10.0, 0.0, 400)
    peak = max(s.speed_mm_s for s in out)
    assert peak / 10.0 - 1.0 == pytest.approx(math.exp(-0.5 * math.pi / math.sqrt(0.75)), abs=0.01)
    assert out[-1].speed_mm_s == pytest.approx(10.0, rel=1e-3)
    q = MotorParams(velocity_damping=1 / math.sqrt(2), velocity_bandwidth_hz=20.0)
    assert q.natural_frequency_rad_s == pytest.approx(2 * math.pi * 20.0, rel=1e-6)


@pytest.mark.parametrize("damping", [0.5, 0.75, 1.0])
def test_velocity_loop_is_three_decibels_down_at_its_bandwidth(damping):
    """Driven by a sine at its stated bandwidth, the loop's speed settles at 1/sqrt(2) of the
    reference's amplitude: the bandwidth means what the device ranges say, measured on the
    stepped loop rather than read back from the formula that set its natural frequency."""
    p = MotorParams(velocity_bandwidth_hz=25.0, velocity_damping=damping)
    dt = 0.0001
    loop = VelocityLoop.for_step(p, dt)
    w = 2 * math.pi * 25.0
    s = MotorState()
    speeds, times = [], []
    for k in range(round(1.0 / dt)):
        t = k * dt
        s = step_motor(p, loop, s, dt, 10.0 * math.sin(w * t), 0.0, 50.0)
        if t >= 0.6:  # 15 periods of settling
            speeds.append(s.speed_mm_s)
            times.append(t + dt)
    t, v = np.array(times), np.array(speeds)
    amplitude = math.hypot(2 * np.mean(v * np.sin(w * t)), 2 * np.mean(v * np.cos(w * t)))
    assert amplitude / 10.0 == pytest.approx(1 / math.sqrt(2), rel=0.01)


def test_current_limit_caps_the_acceleration_hand_worked():
    """Unloaded at 2 A: F = I k_T N / r = 2 * 12.9e-3 * 66 / 0.02 = 85.1 N on 10.24 kg gives
    8.3 m/s^2; the loop asks for far more on a 400 mm/s step, so the speed ramps at that."""
    p = MotorParams(rotor_inertia_gcm2=9.4)
    out = _run_motor(p, 400.0, 0.0, 20, limit=2.0)
    accel = (out[10].speed_mm_s - out[5].speed_mm_s) / 0.005  # mm/s^2
    assert accel == pytest.approx(85.14 / 10.24 * 1000.0, rel=0.01)
    assert out[10].current_a == pytest.approx(2.0)


def test_a_load_beyond_the_current_limit_pulls_the_motor_back():
    p = MotorParams()
    holding = p.current_limit_a * p.torque_constant_mnm_per_a * p.gear_ratio
    holding *= p.gear_efficiency / p.pulley_radius_mm  # N the limit holds
    out = _run_motor(p, 50.0, 1.5 * holding, 50, limit=p.current_limit_a)
    assert out[-1].speed_mm_s < 0.0


def test_motor_speed_line():
    p = MotorParams()
    assert p.max_cable_speed_mm_s(0.0, True) == pytest.approx(17_800 / 66 * 2 * math.pi / 60 * 20.0)
    assert p.max_cable_speed_mm_s(200.0, True) < p.max_cable_speed_mm_s(0.0, True)


def _quiet_imu(**changes) -> ImuParams:
    base = {
        "angle_noise_deg": 0.0,
        "rate_noise_dps": 0.0,
        "rate_bias_dps": 0.0,
        "bias_walk_dps_per_sqrt_s": 0.0,
        "mounting_offset_deg": 0.0,
        "soft_tissue_deg": 0.0,
        "drop_fraction": 0.0,
        "jitter_s": 0.0,
    }
    return ImuParams(**{**base, **changes})


def _imu_run(params: ImuParams, seconds: float, motion=lambda t: (t, 0.0, 0.0, 0.0)):
    imu = LegImu(params, 1.0, np.random.default_rng(3))
    samples = []
    for k in range(round(seconds * 1000)):
        t = k * 0.001
        imu.record(t, *motion(t))
        samples += imu.arrivals(t)
    return imu, samples


def test_imu_samples_on_its_own_drifting_clock_with_latency():
    """At +200 ppm the period is 10.002 ms; a sample of the ramp angle = t shows the motion of
    its tick (within the 1 ms the motion is recorded at) and arrives a latency later."""
    _, samples = _imu_run(_quiet_imu(clock_drift_ppm=200.0, latency_s=0.020), 20.0)
    assert len(samples) == pytest.approx(20.0 / 0.010002, abs=3)
    ticks = np.array([s.shank for s in samples])  # the angle is the time
    assert np.median(np.diff(ticks)) == pytest.approx(0.010002, abs=0.0011)
    arrivals = np.array([s.arrival_s for s in samples])
    assert np.all((arrivals - ticks >= 0.020 - 1e-9) & (arrivals - ticks <= 0.021 + 1e-9))


def test_imu_jitter_and_drops():
    _, samples = _imu_run(_quiet_imu(jitter_s=0.002, drop_fraction=0.05, latency_s=0.02), 60.0)
    assert len(samples) == pytest.approx(6000 * 0.95, rel=0.02)
    lag = np.array([s.arrival_s - s.shank for s in samples])
    assert lag.min() == pytest.approx(0.018, abs=0.0005) and lag.max() <= 0.0231


def test_soft_tissue_wobble_after_a_heel_strike():
    """A 1.5 deg, 12 Hz, zeta 0.3 wobble: its first peak near a quarter period, decaying by
    exp(-zeta w t)."""
    params = _quiet_imu(soft_tissue_deg=1.5, soft_tissue_hz=12.0, soft_tissue_damping=0.3)
    imu = LegImu(params, 1.0, np.random.default_rng(0))
    imu.tissue.heel_strike(0.0)
    angles = np.array([imu.tissue.at(k * 0.0005)[0] for k in range(400)])
    amplitude = imu.tissue._amplitude
    assert 1.05 <= amplitude <= 1.95  # +-30 % stride to stride
    assert 0.6 * amplitude < angles.max() < amplitude
    assert abs(imu.tissue.at(1.0)[0]) < 1e-3 * amplitude


def test_load_cell_gain_filter_and_drift():
    """A 300 Hz first-order amplifier reaches 1 - 1/e of a step after 0.53 ms, i.e. within
    the first two samples; a 3 % gain error scales the force; the zero drifts linearly."""
    params = LoadCellParams(noise_n=0.0, offset_n=1.5, gain_error=0.03, lowpass_hz=300.0)
    cell = LoadCell(params, np.random.default_rng(2), 0.001)
    readings = [cell.read(100.0) for _ in range(20)]
    assert readings[0] == pytest.approx(1.5 + 103.0 * (1 - math.exp(-2 * math.pi * 0.3)))
    assert readings[-1] == pytest.approx(104.5, abs=1e-3)
    drifting = LoadCell(
        LoadCellParams(noise_n=0.0, zero_drift_n_per_min=2.0), np.random.default_rng(2), 0.001
    )
    values = [drifting.read(0.0) for _ in range(60_000)]
    assert values[-1] - values[0] == pytest.approx(2.0, rel=1e-3)
    noisy = LoadCell(LoadCellParams(noise_n=0.3), np.random.default_rng(2), 0.001)
    settled = [noisy.read(80.0) for _ in range(5100)][100:]  # past the filter's rise
    assert np.std(settled) == pytest.approx(0.3, rel=0.05)


def _walking_person(**changes) -> Person:
    person = Person(PersonParams(**changes), seed=4, start_s=0.0)
    for k in range(3000):  # past the gait initiation
        person.step(k * 0.001, 0.001, person.params.speed)
    return person


def test_ankle_yields_to_the_cable_in_stance_only():
    """The assistive torque F r plantarflexes a 0.08 N m/deg/kg ankle: 1.7 deg at 100 N, r 0.1 m,
    74 kg, once the yield's lag has passed; the shank (carried by the body) does not move, a
    swinging foot is free, and the foot's gyroscope sees the yield's rate (the pitch and the
    rate agree)."""
    free, pulled = (_walking_person(mass_kg=74.0, lever_arm_mm=100.0) for _ in range(2))
    tau = pulled.yield_time_constant_s
    full = 100.0 * 0.1 / (0.08 * 74.0)
    stance_for = swing_for = 0.0
    checked = set()
    previous = None
    for k in range(2000):
        t = 3.0 + k * 0.001
        free.step(t, 0.001, free.params.speed)
        pulled.step(t, 0.001, pulled.params.speed)
        a, b = free.kinematics("left", 0.0), pulled.kinematics("left", 100.0)
        assert b.shank_angle == a.shank_angle
        yield_deg = a.foot_pitch - b.foot_pitch
        stance_for = stance_for + 0.001 if a.in_stance else 0.0
        swing_for = 0.0 if a.in_stance else swing_for + 0.001
        if stance_for > 8 * tau:
            assert yield_deg == pytest.approx(full, rel=1e-3)
            checked.add(True)
        if swing_for > 8 * tau:
            assert abs(yield_deg) < 1e-3 * full
            checked.add(False)
        if previous is not None:  # the rate is the pitch's own: d(yield)/dt
            slope = (yield_deg - previous[0]) / 0.001
            assert a.foot_rate - b.foot_rate == pytest.approx(slope, abs=0.06 * full / tau)
        previous = (yield_deg, a.foot_rate - b.foot_rate, a.in_stance)
    assert checked == {True, False}


def test_ankle_yield_follows_a_force_step_with_its_lag():
    """A 100 N step: 1 - 1/e of the yield after one time constant, all of it after eight."""
    person = _walking_person(mass_kg=74.0, lever_arm_mm=100.0)
    while not person.kinematics("left", 0.0).in_stance:
        person.step(person.t, 0.001, person.params.speed)
    tau = person.yield_time_constant_s
    full = 100.0 * 0.1 / (0.08 * 74.0)
    reference = Person(person.params, seed=4, start_s=0.0)
    reference.legs = person.legs  # the same leg, read without force: the yield is the difference
    steps = round(tau / 0.001)
    for _ in range(steps):
        person.t += 0.001
        pulled = person.kinematics("left", 100.0)
    reference.t = person.t
    yield_deg = reference.kinematics("left", 0.0).foot_pitch - pulled.foot_pitch
    assert yield_deg == pytest.approx(full * (1.0 - math.exp(-1.0)), rel=0.02)


def test_stride_times_vary_by_two_percent_around_the_gaits():
    person = _walking_person(stride_cv=0.02)
    for k in range(150_000):
        person.step(3.0 + k * 0.001, 0.001, person.params.speed)
    strides = np.diff(person.legs["left"].heel_strikes)[2:]
    assert len(strides) > 100
    assert np.mean(strides) == pytest.approx(person.shape().stride_time, rel=0.01)
    assert np.std(strides) / np.mean(strides) == pytest.approx(0.02, rel=0.25)

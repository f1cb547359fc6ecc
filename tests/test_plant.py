"""The HIL's plant models, each against the data or datasheet numbers it stands for."""

import itertools
import math

import numpy as np
import pytest

from hil.gait_model import RAMP_GRADE_DEG, gait_shape
from hil.plant.cable import CableParams, CableState, step_cable
from hil.plant.human import Person, PersonParams
from hil.plant.motor import MotorParams, MotorState, step_motor
from hil.plant.sensors import ImuParams, ImuSensor, LoadCell, LoadCellParams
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
    drawn = [stream() for _ in range(3 * NOISE_BLOCK + 7)]  # across block boundaries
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


def test_cable_hysteresis_slack_and_linear_fit():
    p = CableParams(migration_final_mm=0.0)
    s = CableState()
    loading, unloading = [], []
    forces, lengths = [], []
    for cycle in range(3):
        for x in list(np.linspace(30.4, 44.4, 300)) + list(np.linspace(44.4, 30.4, 300)):
            prev = s.stretch_mm
            s = step_cable(p, s, 0.001, x, 0.0, 0.0)
            if cycle == 2:
                (loading if s.stretch_mm > prev else unloading).append((x, s.force_n))
                forces.append(s.force_n)
                lengths.append(x)
    mid = 37.4
    up = min(loading, key=lambda e: abs(e[0] - mid))[1]
    down = min(unloading, key=lambda e: abs(e[0] - mid))[1]
    assert up > down * 1.1  # loading above unloading (Fig. S3)
    slope, icept = np.polyfit(lengths, forces, 1)
    fit = slope * np.asarray(lengths) + icept
    r2 = 1 - np.sum((np.asarray(forces) - fit) ** 2) / np.sum((forces - np.mean(forces)) ** 2)
    assert slope == pytest.approx(12.5, rel=0.05) and 0.95 < r2 < 0.999
    assert step_cable(p, CableState(), 0.001, 20.0, 0.0, 0.0).force_n == 0.0  # slack


def test_suit_migration_settles_in_about_ten_loaded_cycles():
    p = CableParams()
    s = CableState()
    per_cycle = []
    for _ in range(12):
        for _k in range(350):  # a stance of 0.35 s loaded to about 100 N
            s = step_cable(p, s, 0.001, p.baseline_mm + s.migration_mm + 8.0, 0.0, 0.0)
        for _ in range(650):
            s = step_cable(p, s, 0.001, 0.0, 0.0, 0.0)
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


def test_motor_speed_limits_and_bandwidth():
    p = MotorParams()
    assert p.max_cable_speed_mm_s(0.0, True) == pytest.approx(17_800 / 66 * 2 * math.pi / 60 * 20.0)
    assert p.max_cable_speed_mm_s(200.0, True) < p.max_cable_speed_mm_s(0.0, True)
    s = MotorState()
    tau = 1 / (2 * math.pi * p.velocity_bandwidth_hz)
    for _ in range(round(tau / 0.0001)):
        s = step_motor(p, s, 0.0001, 100.0, 0.0, True)
    assert s.speed_mm_s == pytest.approx(100.0 * (1 - math.exp(-1)), rel=0.02)
    assert step_motor(p, s, 0.001, 100.0, 0.0, False).speed_mm_s == 0.0  # unpowered


def test_imu_latency_and_noise():
    sensor = ImuSensor(
        ImuParams(
            latency_s=0.010,
            angle_noise_deg=0.0,
            rate_noise_dps=0.0,
            mounting_offset_deg=0.0,
            rate_bias_dps=0.0,
        ),
        1.0,
        np.random.default_rng(0),
    )
    for k in range(100):
        sensor.record(k * 0.001, float(k), 0.0)
    pitch, _ = sensor.read(0.099)
    assert pitch == pytest.approx(89.0)  # the motion of 10 ms before
    noisy = ImuSensor(ImuParams(latency_s=0.0), -1.0, np.random.default_rng(1))
    noisy.record(0.0, 10.0, 5.0)
    readings = np.array([noisy.read(0.0) for _ in range(2000)])
    assert np.std(readings[:, 0]) == pytest.approx(0.15, rel=0.1)
    assert np.mean(readings[:, 0]) == pytest.approx(-10.0 + noisy.offset, abs=0.02)


def _walking_person(**changes) -> Person:
    person = Person(PersonParams(**changes), seed=4, start_s=0.0)
    for k in range(3000):  # past the gait initiation
        person.step(k * 0.001, 0.001, person.params.speed)
    return person


def test_ankle_yields_to_the_cable_in_stance_only():
    """The assistive torque F r plantarflexes a 0.08 N m/deg/kg ankle: 1.7 deg at 100 N, r 0.1 m,
    74 kg; the shank (carried by the body) does not move, and a swinging foot is free."""
    person = _walking_person(mass_kg=74.0, lever_arm_mm=100.0)
    checked = set()
    for k in range(2000):
        person.step(3.0 + k * 0.001, 0.001, person.params.speed)
        free, pulled = person.kinematics("left", 0.0), person.kinematics("left", 100.0)
        assert pulled.shank_angle == free.shank_angle
        expected = 100.0 * 0.1 / (0.08 * 74.0) if free.in_stance else 0.0
        assert free.foot_pitch - pulled.foot_pitch == pytest.approx(expected)
        assert pulled.dorsiflexion == pytest.approx(free.dorsiflexion - expected)
        checked.add(free.in_stance)
    assert checked == {True, False}


def test_stride_times_vary_by_two_percent_around_the_gaits():
    person = _walking_person(stride_cv=0.02)
    for k in range(150_000):
        person.step(3.0 + k * 0.001, 0.001, person.params.speed)
    strides = np.diff(person.legs["left"].heel_strikes)[2:]
    assert len(strides) > 100
    assert np.mean(strides) == pytest.approx(person.shape().stride_time, rel=0.01)
    assert np.std(strides) / np.mean(strides) == pytest.approx(0.02, rel=0.25)


def test_load_cell_noise_and_zero_offset():
    cell = LoadCell(LoadCellParams(noise_n=0.3, offset_n=1.5), np.random.default_rng(2))
    readings = np.array([cell.read(80.0) for _ in range(5000)])
    assert np.mean(readings) == pytest.approx(81.5, abs=0.02)
    assert np.std(readings) == pytest.approx(0.3, rel=0.05)


def test_current_limit_stops_the_winding_accelerating():
    """At the current limit the motor holds its speed against the cable instead of speeding up
    (the torque the speed/torque line needs is not there)."""
    p = MotorParams()
    limit_tension = p.current_limit_a * p.torque_constant_mnm_per_a * p.gear_ratio
    limit_tension *= p.gear_efficiency / p.pulley_radius_mm
    s = MotorState(speed_mm_s=50.0)
    for _ in range(100):
        s = step_motor(p, s, 0.001, 400.0, 1.2 * limit_tension, True)
    assert s.speed_mm_s == pytest.approx(50.0)
    assert s.current_a == pytest.approx(p.current_limit_a)
    s = step_motor(p, s, 0.001, 400.0, 0.8 * limit_tension, True)
    assert s.speed_mm_s > 50.0

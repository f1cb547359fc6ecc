"""The emulated world behind the bus: a person on a treadmill, the suit and cables on both legs.

Stepped one control period at a time with no clock of its own: in lock-step each SYNC is a
millisecond of simulated time, in real time a tick of the wall clock. Per period:
``advance`` moves the belt and the person; each drive emulator then calls its leg's
``drive_step`` (motor and cable); the sensor nodes read the IMUs and the load cells.

The parts, each a pure model in ``hil.plant``: the gait (``hil.gait_model``) and its
progression on the belt with the ankle's compliance (``plant.human``), the treadmill protocol
(``plant.treadmill``), the cable and suit (``plant.cable``), the drive and motor
(``plant.motor``) and the sensors (``plant.sensors``).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from firmware_py.canbus import plan
from firmware_py.params import SUBJECTS, Subject
from hil.device import MOUNTING_SIGN, Device, nominal_device
from hil.faults import FaultSpec
from hil.plant.cable import CableState, step_cable
from hil.plant.human import LegKinematicsTruth, Person, PersonParams
from hil.plant.motor import MotorState, VelocityLoop, step_motor
from hil.plant.sensors import LegImu, LoadCell
from hil.plant.treadmill import Treadmill

SIDES = ("left", "right")
ACTIVITIES = ("LW", "LR", "RA", "RD")
DT = 1.0 / plan.CONTROL_RATE_HZ
BACKDRIVE_MM_S_PER_N = 4.0  # an unpowered 66:1 gearhead yields to the cable's pull
END_MARGIN_S = 0.2


@dataclass(frozen=True)
class RigConfig:
    activity: str = "LW"
    speed: float = 1.33
    slope_deg: float | None = None
    gait_cycles: int = 30
    subject: Subject = field(default_factory=lambda: SUBJECTS["P1"])
    seed: int = 0
    perturb: str = "none"
    stand_s: float = 5.0
    device: Device = field(default_factory=nominal_device)
    faults: tuple[FaultSpec, ...] = ()  # injected by the node set at their onsets (hil.faults)

    def __post_init__(self) -> None:
        if self.activity not in ACTIVITIES:
            raise ValueError(f"activity must be one of {', '.join(ACTIVITIES)}")

    def person_params(self) -> PersonParams:
        return PersonParams(
            activity=self.activity,
            speed=self.speed,
            slope_deg=self.slope_deg,
            mass_kg=self.subject.mass_kg,
            lever_arm_mm=self.device.true_lever_arm(self.subject.lever_arm_mm),
        )


def _walk(person: Person, treadmill: Treadmill, stand_s: float, t: float, dt: float) -> None:
    """The belt from ``t`` to ``t + dt`` (its protocol follows the left leg's stride), then the
    person on it."""
    left = person.legs["left"]
    stride = math.floor(left.phase) if t + dt > stand_s else -1
    belt = treadmill.step(t + dt, dt, stride, left.fraction)
    person.step(t, dt, belt)


class CommandDelay:
    """The drive's command pipeline: the reference its velocity loop sees is the target of
    ``delay_ms`` ago, interpolated between the 1 ms steps."""

    def __init__(self, delay_ms: float) -> None:
        self.whole = int(delay_ms)
        self.fraction = delay_ms - self.whole
        self._past: deque[float] = deque([0.0] * (self.whole + 2), maxlen=self.whole + 2)

    def step(self, target: float) -> float:
        """This step's target in; the reference the velocity loop sees now out."""
        past = self._past
        past.append(target)
        newer, older = past[-1 - self.whole], past[-2 - self.whole]
        return newer + self.fraction * (older - newer)


class LegWorld:
    """One leg's motor, cable, suit and sensors, on the person's leg."""

    def __init__(
        self, side: str, person: Person, config: RigConfig, rng: np.random.Generator
    ) -> None:
        self.side = side
        self.person = person
        device = config.device
        self.cable_params = device.for_lever_arm(config.subject.lever_arm_mm)
        self.motor_params = device.drive
        self.loop = VelocityLoop.for_step(device.drive, DT)
        self.delay = CommandDelay(device.drive.command_delay_ms)
        self.motor = MotorState()
        self.cable = CableState()
        self.imu = LegImu(
            device.imu, MOUNTING_SIGN[side], np.random.default_rng(rng.integers(1 << 31))
        )
        self.load_cell = LoadCell(
            device.load_cell, np.random.default_rng(rng.integers(1 << 31)), DT
        )
        self.kin = person.kinematics(side, 0.0)
        self.last_reading = 0.0
        self.powered = False  # the drive powers the motor (its CiA 402 state), as last stepped
        self.jammed = False  # an injected fault: the gear train turns no more, either way
        self._strikes_seen = 0

    @property
    def heel_strikes(self) -> np.ndarray:
        return np.asarray(self.person.legs[self.side].heel_strikes)

    @property
    def foot_offs(self) -> np.ndarray:
        return np.asarray(self.person.legs[self.side].foot_offs)

    def sense(self, t: float) -> None:
        """The person moved: this leg's angles now, as the IMUs will see them."""
        self.kin = kin = self.person.kinematics(self.side, self.cable.force_n)
        strikes = self.person.legs[self.side].heel_strikes
        if len(strikes) > self._strikes_seen:
            self._strikes_seen = len(strikes)
            self.imu.tissue.heel_strike(strikes[-1])
        self.imu.record(t, kin.shank_angle, kin.shank_rate, kin.foot_pitch, kin.foot_rate)

    def drive_step(
        self, t: float, dt: float, speed_mm_s: float, powered: bool, current_limit_a: float
    ) -> tuple[float, float, float]:
        """Motor and cable over ``dt``; returns (retraction mm, speed mm/s, current A)."""
        self.powered = powered
        if dt > 0.0:
            reference = self.delay.step(speed_mm_s if powered else 0.0)
            if self.jammed:  # held where it is; powered, the velocity loop saturates
                current = math.copysign(current_limit_a, reference) if powered else 0.0
                m = MotorState(0.0, self.motor.retraction_mm, current, 0.0)
            elif powered:
                m = step_motor(
                    self.motor_params,
                    self.loop,
                    self.motor,
                    dt,
                    reference,
                    self.cable.motor_tension_n,
                    current_limit_a,
                )
            else:  # the motor is free: the cable pulls it out until its tension is gone
                back = BACKDRIVE_MM_S_PER_N * self.cable.force_n
                m = MotorState(-back, self.motor.retraction_mm - back * dt, 0.0, 0.0)
            self.motor = m
            self.cable = step_cable(
                self.cable_params, self.cable, dt, m.retraction_mm, self.kin.dorsiflexion
            )
        return self.motor.retraction_mm, self.motor.speed_mm_s, self.motor.current_a

    def load_cell_force(self) -> float:
        """What the load cell amplifier digitises now (also kept as ``last_reading``)."""
        self.last_reading = self.load_cell.read(self.cable.force_n)
        return self.last_reading

    def truth(self) -> LegKinematicsTruth:
        return self.kin


class Rig:
    """The person, the treadmill and both legs' hardware."""

    # Slotted (its end worked out once in ``_end_s``, not by a cached_property): once an
    # instance's __dict__ is written to directly, as cached_property does, CPython 3.11
    # specialises none of its attribute loads, read every SYNC
    __slots__ = ("_end_s", "config", "legs", "person", "t", "treadmill")

    def __init__(self, config: RigConfig) -> None:
        self.config = config
        self.person = Person(config.person_params(), seed=config.seed, start_s=config.stand_s)
        self.treadmill = Treadmill(config.speed, config.perturb, config.gait_cycles, config.seed)
        rng = np.random.default_rng(config.seed + 1)
        self.legs = {side: LegWorld(side, self.person, config, rng) for side in SIDES}
        self.t = 0.0
        self._end_s: float | None = None

    @property
    def end_s(self) -> float:
        """When the run ends: the left leg's gait cycles done (``_planned_end``), worked out
        when first asked for. The HIL's process never asks (the controller ends the run),
        and it starts 0.2-0.4 s sooner for it."""
        if self._end_s is None:
            self._end_s = self._planned_end()
        return self._end_s

    @property
    def description(self) -> str:
        c = self.config
        shape = self.person.shape()
        return (
            f"{c.activity} {c.speed:g} m/s, slope {shape.slope_deg:+.1f} deg, stride "
            f"{shape.stride_time:.3f} s, perturbations: {c.perturb} (fitted gait model, "
            f"hil/gait_model.json)"
        )

    @property
    def strides(self) -> int:
        return self.config.gait_cycles

    def advance(self, t: float) -> None:
        """Belt and person from the previous period to ``t``; then the legs sense."""
        if t > self.t:
            _walk(self.person, self.treadmill, self.config.stand_s, self.t, t - self.t)
            self.t = t
        for leg in self.legs.values():
            leg.sense(t)

    def _planned_end(self) -> float:
        """When the left leg has completed its gait cycles: the person's progression does not
        depend on the cable, so a copy of the person and the treadmill, with the same seeds,
        tells it in advance."""
        c = self.config
        if c.gait_cycles == 0:
            return c.stand_s  # standing only (identification)
        person = Person(c.person_params(), seed=c.seed, start_s=c.stand_s)
        treadmill = Treadmill(c.speed, c.perturb, c.gait_cycles, c.seed)
        t = 0.0
        while len(person.legs["left"].heel_strikes) < c.gait_cycles + 1:
            _walk(person, treadmill, c.stand_s, t, DT)
            t += DT
            if t > 36_000:
                raise RuntimeError("the person never completes the gait cycles")
        return round(t + END_MARGIN_S, 3)

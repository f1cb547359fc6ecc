"""Drive and motor: an Elmo velocity loop on a Maxon EC-4pole with a 66:1 gearhead.

The parts named in the paper's Data File S1: EC-4pole 22, 90 W, 24 V (part 305013); planetary
gearhead GP 22 HP, 66:1 (part 326665); encoder ENC 16 EASY (part 499361). Motor data at the
nominal 24 V, as recalled from maxon's catalogue (no datasheet is reachable from this machine:
check them against yours; ``MotorParams`` holds them all):

* no-load speed 17 800 rpm, speed constant 742 rpm/V, torque constant 12.9 mNm/A;
* terminal resistance 0.484 ohm, so stall current 49.6 A and stall torque 638 mNm, and a
  speed/torque gradient of 27.8 rpm/mNm (``tests/test_plant.py`` checks the set against the
  relations every DC motor's data obey: k_T k_n = 30000/pi, gradient = R / k_T^2);
* the drive limits the current to ``current_limit_a``; gearhead efficiency 0.7, reduction 66;
* encoder 1024 counts per turn, 4096 quadrature increments (``DriveScaling``).

The drive closes its velocity loop with a finite bandwidth: the motor speed follows the command
through a first-order lag, cannot exceed the speed the speed/torque line leaves at the present
load, and with the current at its limit the motor cannot accelerate against the cable: that
maximum speed is what the paper blames for its early-stance error in running.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple


@dataclass(frozen=True, slots=True)
class MotorParams:
    nominal_voltage_v: float = 24.0
    no_load_speed_rpm: float = 17_800.0
    speed_constant_rpm_per_v: float = 742.0
    torque_constant_mnm_per_a: float = 12.9
    terminal_resistance_ohm: float = 0.484
    speed_torque_gradient_rpm_per_mnm: float = 27.8
    current_limit_a: float = 10.0
    gear_ratio: float = 66.0
    gear_efficiency: float = 0.7
    pulley_radius_mm: float = 20.0
    velocity_bandwidth_hz: float = 40.0  # the drive's speed loop

    def motor_torque_mnm(self, tension_n: float) -> float:
        """Motor torque that holds a cable tension at the pulley (through the gearhead)."""
        return tension_n * self.pulley_radius_mm / (self.gear_ratio * self.gear_efficiency)

    def cable_speed_mm_s(self, motor_rpm: float) -> float:
        return motor_rpm / self.gear_ratio * 2.0 * math.pi / 60.0 * self.pulley_radius_mm

    def max_cable_speed_mm_s(self, tension_n: float, winding_in: bool) -> float:
        """The speed/torque line: the fastest the cable moves at this tension."""
        torque = self.motor_torque_mnm(tension_n) if winding_in else 0.0
        rpm = self.no_load_speed_rpm - self.speed_torque_gradient_rpm_per_mnm * torque
        return max(0.0, self.cable_speed_mm_s(rpm))


class MotorState(NamedTuple):
    """The motor's state after a step (a NamedTuple: built every millisecond)."""

    speed_mm_s: float = 0.0  # cable speed at the pulley, retraction positive
    retraction_mm: float = 0.0
    current_a: float = 0.0


def step_motor(
    p: MotorParams,
    s: MotorState,
    dt: float,
    speed_command_mm_s: float,
    motor_tension_n: float,
    powered: bool,
) -> MotorState:
    """Advance the motor by ``dt``. Unpowered, the motor is free: the cable pulls it out
    until its tension is gone (a backdrivable gearhead), which the caller models as slack."""
    if not powered:
        return MotorState(0.0, s.retraction_mm, 0.0)
    limit = p.max_cable_speed_mm_s(motor_tension_n, speed_command_mm_s >= 0.0)
    target = max(-limit, min(limit, speed_command_mm_s))
    torque = p.motor_torque_mnm(motor_tension_n)
    current = torque / p.torque_constant_mnm_per_a
    if current > p.current_limit_a and target > s.speed_mm_s:
        target = min(s.speed_mm_s, target)  # no torque left to accelerate the winding
    alpha = 1.0 - math.exp(-2.0 * math.pi * p.velocity_bandwidth_hz * dt)
    speed = s.speed_mm_s + alpha * (target - s.speed_mm_s)
    x = s.retraction_mm + 0.5 * (s.speed_mm_s + speed) * dt
    return MotorState(speed, x, min(current, p.current_limit_a))

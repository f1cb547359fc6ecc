"""Drive and motor: an Elmo velocity loop on a Maxon EC-4pole with a 66:1 gearhead.

The parts named in the paper's Data File S1: EC-4pole 22, 90 W, 24 V (part 305013); planetary
gearhead GP 22 HP, 66:1 (part 326665); encoder ENC 16 EASY (part 499361). Motor data at the
nominal 24 V, as recalled from maxon's catalogue (no datasheet is reachable from this machine:
check them against yours; ``MotorParams`` holds them all):

* no-load speed 17 800 rpm, speed constant 742 rpm/V, torque constant 12.9 mNm/A;
* terminal resistance 0.484 ohm, so stall current 49.6 A and stall torque 638 mNm, and a
  speed/torque gradient of 27.8 rpm/mNm;
* rotor inertia: 5.54 g cm^2 for the 90 W motor in maxon's data as tabulated in the public
  repository nzge/bionics (its README's Table A1; the 8.9 g cm^2 recalled first is the 120 W
  motor's, 8.91 there), and the gearhead's about 0.5 g cm^2 at its input (as recalled): through
  66:1 on a 20 mm pulley that is ``J N^2 / r^2``, 6.6-11 kg moved with the cable. The recalled
  winding agrees with that table's: the winding-free mechanical time constant ``R J / k_T^2``
  comes out 1.61 ms against its 1.66 ms (``tests/test_plant.py``);
* gearhead efficiency about 0.7 (three stages) and a backlash of about 1 deg at the output
  (the backlash is part of the cable's lost motion, ``hil.plant.cable``);
* encoder 1024 counts per turn, 4096 quadrature increments (``DriveScaling``).

**The velocity loop.** The drive's loop makes the speed follow its reference (the profiled
target velocity, after the drive's own command delay) as a second-order system of natural
frequency ``w_n`` and damping ``zeta``: ``v'' = w_n^2 (v_ref - v) - 2 zeta w_n v'``, stepped
exactly (the transition matrix of the 1 ms step is computed once). The acceleration costs
current: ``i = (J a_motor + tau_load) / k_T``, with the load's torque through the gearhead
(divided by its efficiency when the motor pulls, multiplied when the cable pulls it back). At the
drive's current limit (Elmo's 0x6073 of 0x6075) the motor cannot accelerate any faster: in a
fast push-off, that and the speed/torque line are what the paper blames for its early-stance
error in running.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

#: the GP 22 HP gearhead's inertia at its input shaft, g cm^2 (as recalled from maxon's data)
GEARHEAD_INPUT_INERTIA_GCM2 = 0.5


@dataclass(frozen=True, slots=True)
class MotorParams:
    nominal_voltage_v: float = 24.0
    no_load_speed_rpm: float = 17_800.0
    speed_constant_rpm_per_v: float = 742.0
    torque_constant_mnm_per_a: float = 12.9
    terminal_resistance_ohm: float = 0.484
    speed_torque_gradient_rpm_per_mnm: float = 27.8
    rotor_inertia_gcm2: float = 8.25  # rotor and gearhead, at the motor shaft (hil.device)
    gear_ratio: float = 66.0
    gear_efficiency: float = 0.7
    pulley_radius_mm: float = 20.0
    velocity_bandwidth_hz: float = 27.5  # -3 dB bandwidth of the closed velocity loop
    velocity_damping: float = 0.75
    command_delay_ms: float = 1.0  # from the target velocity to the loop's reference
    #: the drive's stored limit: it goes into the drive's dictionary (0x6073 per mille of
    #: 0x6075) at power-on, and the motor is stepped with whatever the dictionary holds then
    current_limit_a: float = 7.0
    natural_frequency_rad_s: float = field(init=False)
    #: J N^2 / r^2: the rotor and gear inertia as a mass moving with the cable, kg
    reflected_mass_kg: float = field(init=False)
    #: the cable force one ampere holds through the gearhead, N/A (k_T N / r)
    force_per_ampere_n: float = field(init=False)
    # the motor torque per newton of cable, pulling (through the gearhead's loss) and pulled
    # back (helped by it), mNm/N; and the cable speed per motor rpm, mm/s
    _torque_pulling: float = field(init=False, repr=False)
    _torque_pulled: float = field(init=False, repr=False)
    _mm_s_per_rpm: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # the natural frequency that puts the second-order loop's -3 dB point at the bandwidth
        z2 = self.velocity_damping**2
        ratio = math.sqrt(1.0 - 2.0 * z2 + math.sqrt(4.0 * z2 * z2 - 4.0 * z2 + 2.0))
        w_bw = 2.0 * math.pi * self.velocity_bandwidth_hz
        derived = {
            "natural_frequency_rad_s": w_bw / ratio,
            "reflected_mass_kg": self.rotor_inertia_gcm2
            * 1e-7
            * self.gear_ratio**2
            / (self.pulley_radius_mm * 1e-3) ** 2,
            "force_per_ampere_n": self.torque_constant_mnm_per_a
            * self.gear_ratio
            / self.pulley_radius_mm,
            "_torque_pulling": self.pulley_radius_mm / self.gear_ratio / self.gear_efficiency,
            "_torque_pulled": self.pulley_radius_mm / self.gear_ratio * self.gear_efficiency,
            "_mm_s_per_rpm": 2.0 * math.pi / 60.0 * self.pulley_radius_mm / self.gear_ratio,
        }
        for name, value in derived.items():  # computed once: step_motor runs every ms
            object.__setattr__(self, name, value)

    def motor_torque_mnm(self, tension_n: float, pulling: bool = True) -> float:
        """Motor torque that holds a cable tension at the pulley (through the gearhead)."""
        return tension_n * (self._torque_pulling if pulling else self._torque_pulled)

    def cable_speed_mm_s(self, motor_rpm: float) -> float:
        return motor_rpm * self._mm_s_per_rpm

    def max_cable_speed_mm_s(self, tension_n: float, winding_in: bool) -> float:
        """The speed/torque line: the fastest the cable moves at this tension."""
        torque = tension_n * self._torque_pulling if winding_in else 0.0
        rpm = self.no_load_speed_rpm - self.speed_torque_gradient_rpm_per_mnm * torque
        speed = rpm * self._mm_s_per_rpm
        return speed if speed > 0.0 else 0.0


@dataclass(slots=True)
class MotorState:
    """The motor's state after a step (built every millisecond)."""

    speed_mm_s: float = 0.0  # cable speed at the pulley, retraction positive
    retraction_mm: float = 0.0
    current_a: float = 0.0
    acceleration_mm_s2: float = 0.0


@dataclass(frozen=True, slots=True)
class VelocityLoop:
    """The exact 1-step discretisation of the second-order loop for one ``dt``: the state
    ``(v, a)`` maps to ``(f_vv v + f_va a + g_v v_ref, f_av v + f_aa a + g_a v_ref)``."""

    f_vv: float
    f_va: float
    f_av: float
    f_aa: float
    g_v: float
    g_a: float

    @classmethod
    def for_step(cls, p: MotorParams, dt: float) -> VelocityLoop:
        w, z = p.natural_frequency_rad_s, p.velocity_damping
        # x' = A x + b v_ref, A = [[0, 1], [-w^2, -2 z w]], b = [0, w^2]: exp(A dt) by its
        # Taylor series (w dt < 1.5 at the bandwidths allowed: 30 terms are exact to rounding)
        a = ((0.0, 1.0), (-w * w, -2.0 * z * w))
        phi = [[1.0, 0.0], [0.0, 1.0]]
        term = [[1.0, 0.0], [0.0, 1.0]]
        for k in range(1, 30):
            term = [
                [sum(term[i][m] * a[m][j] for m in range(2)) * dt / k for j in range(2)]
                for i in range(2)
            ]
            phi = [[phi[i][j] + term[i][j] for j in range(2)] for i in range(2)]
        # the steady state of a constant v_ref is (v_ref, 0): g = (I - phi) (1, 0)
        return cls(phi[0][0], phi[0][1], phi[1][0], phi[1][1], 1.0 - phi[0][0], -phi[1][0])


def step_motor(
    p: MotorParams,
    loop: VelocityLoop,
    s: MotorState,
    dt: float,
    reference_mm_s: float,
    motor_tension_n: float,
    current_limit_a: float,
) -> MotorState:
    """Advance the powered motor by ``dt`` towards the loop's reference speed."""
    limit = p.max_cable_speed_mm_s(motor_tension_n, reference_mm_s >= 0.0)
    # saturated by comparisons, as firmware_py.core.bounds.clamp does (min and max parse
    # their arguments as keywords on CPython 3.11, 70 ns a call)
    if reference_mm_s < -limit:
        reference = -limit
    else:
        reference = reference_mm_s if reference_mm_s < limit else limit
    v, a = s.speed_mm_s, s.acceleration_mm_s2
    v_new = loop.f_vv * v + loop.f_va * a + loop.g_v * reference
    a_new = loop.f_av * v + loop.f_aa * a + loop.g_a * reference
    # the current for this step's mean acceleration and the load
    mass = p.reflected_mass_kg
    load_current = (
        motor_tension_n
        * (p._torque_pulling if v_new >= 0.0 else p._torque_pulled)
        / p.torque_constant_mnm_per_a
    )
    force_per_ma = p.force_per_ampere_n  # N per A
    accel = (v_new - v) / dt  # mm/s^2
    current = (mass * accel * 1e-3) / force_per_ma + load_current
    if abs(current) > current_limit_a:
        # saturated: the acceleration the remaining current gives, and the loop's state with it
        sign = 1.0 if current > 0 else -1.0
        spare = sign * current_limit_a - load_current
        accel = spare * force_per_ma / mass * 1e3
        v_new, a_new = v + accel * dt, accel
        current = sign * current_limit_a
    if v_new > limit:
        v_new = limit
    elif v_new < -limit:
        v_new = -limit
    x = s.retraction_mm + 0.5 * (v + v_new) * dt
    return MotorState(v_new, x, current, a_new)

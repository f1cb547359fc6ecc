"""The artificial tendon as it really behaves: series stiffness with hysteresis, slack, sheath
friction and the suit's migration.

Geometry as in ``firmware_py.core.tendon`` (cable retraction ``x`` positive winds in), but with
the emulated person's *true* values: the cable is taut from ``x_taut = x0 + m - r theta_DF``, and
the tension at the heel load cell is

    F = K_all * stretch * (1 + eta * s),      stretch = x - x_taut > 0, else F = 0 (slack),

where ``s`` in [-1, 1] is a hysteresis state that runs to +1 while the stretch grows and to -1
while it shrinks, over ``hysteresis_mm`` of stretch (a Dahl-type model). The loading branch thus
lies ``eta`` above the linear fit and the unloading one below it: Fig. S3's loop, whose linear
fit gives K_all = 12.5 N/mm at R^2 = 0.9585 (``eta`` = 0.08 gives a fit of about that quality
over 5-180 N).

The Bowden sheath's friction does not change the tension at the heel but the tension the motor
must pull (capstan law, ``T_motor = F exp(mu * wrap * sign(v))``, winding in costs more).

The suit slides down the shank under load and settles after 7-10 assisted cycles (the paper,
Eq. 7): the migration ``m`` approaches ``migration_final_mm`` at a rate proportional to the cable
force, ``dm/dt = (m_final - m) * F / (F_ref * tau)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

DEG = math.pi / 180.0


@dataclass(frozen=True, slots=True)
class CableParams:
    k_all: float = 12.5  # N/mm (Table S1, Fig. S3)
    lever_arm_mm: float = 100.0  # r of the subject (Table S2)
    baseline_mm: float = 30.0  # x0: taut at neutral ankle, before migration, from power-up
    hysteresis_eta: float = 0.08
    hysteresis_mm: float = 1.0
    sheath_mu_wrap: float = 0.35  # mu times the sheath's total wrap angle, rad
    migration_final_mm: float = 4.0
    migration_force_n: float = 100.0  # F_ref
    migration_tau_s: float = 1.2  # at F_ref: ~95 % after 8-10 stances of 0.35 s at peak load


class CableState(NamedTuple):
    """The cable's state after a step (a NamedTuple: built every millisecond)."""

    force_n: float = 0.0  # at the heel load cell
    motor_tension_n: float = 0.0  # at the pulley
    hysteresis: float = 0.0  # s in [-1, 1]
    migration_mm: float = 0.0
    stretch_mm: float = 0.0


def taut_position(p: CableParams, theta_df_deg: float, migration_mm: float) -> float:
    return p.baseline_mm + migration_mm - p.lever_arm_mm * theta_df_deg * DEG


def step_cable(
    p: CableParams,
    s: CableState,
    dt: float,
    retraction_mm: float,
    speed_mm_s: float,
    theta_df_deg: float,
) -> CableState:
    """The cable's tension for a retraction and ankle angle, after ``dt`` of history."""
    stretch = retraction_mm - taut_position(p, theta_df_deg, s.migration_mm)
    d_stretch = stretch - s.stretch_mm
    h = s.hysteresis
    if d_stretch != 0.0:
        direction = 1.0 if d_stretch > 0 else -1.0
        h += abs(d_stretch) / p.hysteresis_mm * (direction - h)
        h = max(-1.0, min(1.0, h))
    force = p.k_all * stretch * (1.0 + p.hysteresis_eta * h) if stretch > 0.0 else 0.0
    wrap = p.sheath_mu_wrap if speed_mm_s >= 0.0 else -p.sheath_mu_wrap
    motor_tension = force * math.exp(wrap)
    m = s.migration_mm
    m += (p.migration_final_mm - m) * force / (p.migration_force_n * p.migration_tau_s) * dt
    return CableState(force, motor_tension, h, m, stretch)

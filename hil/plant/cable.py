"""The artificial tendon as it really behaves: a stiffening suit, slack, a Bowden sheath with
stick-slip and lost motion, hysteresis and the suit's migration.

Geometry as in ``firmware_py.core.tendon`` (retraction ``x`` positive winds in), with the
device's *true* values (``hil.device``). The cable runs from the motor's pulley through a
Bowden sheath to the suit. Per millisecond:

1. **Sheath and lost motion.** The cable's end at the sheath's exit, ``x_e``, follows the
   pulley's ``x_m`` through a dead band: half the lost motion (gear backlash and the cable's
   free play) either way, plus the stretch the sheath's friction can hold,
   ``mu F / k_sheath``. Inside the band the cable sticks; beyond it, it slips and lands on the
   kinetic band (``mu_k = mu_s / stiction``): under a slow pull the force climbs in small
   jumps (stick-slip), and on a reversal the motor travels the whole band before the suit
   feels it. The tension the motor pulls differs from the heel's by what the sheath's
   elasticity holds, at most the static friction: ``T_m = F + clip(k_sheath * dz, +-mu_s F)``.
2. **Suit.** The cable is straight from ``x_taut = x0 + m - r theta_DF``. The first
   ``slack_mm`` of stretch take up the suit's fabric (a toe: ``F = F_toe (s / slack)^2``); beyond
   it the suit stiffens, ``F = F_toe + F_ref (u / u_ref)^n (1 + eta h)`` with ``u = s - slack``
   and ``u_ref = F_ref / K_sec``: the secant stiffness at ``F_ref`` is ``K_sec`` (Fig. S3's
   12.5 N/mm is the paper's linear fit of such a curve, R^2 = 0.9585), the tangent stiffness
   there ``n K_sec``. ``h`` in [-1, 1] is a Dahl-type hysteresis state that runs to +1 while
   the stretch grows and to -1 while it shrinks, over ``hysteresis_mm``: Fig. S3's loop.
3. **Migration.** The suit slides down the shank under load and settles after 7-10 assisted
   cycles (the paper, Eq. 7): ``dm/dt = (m_final - m) F / (F_ref_m tau)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

DEG = math.pi / 180.0


@dataclass(frozen=True, slots=True)
class CableParams:
    """One leg's suit and cable, true values (defaults: the nominal device of ``hil.device``)."""

    secant_stiffness_n_per_mm: float = 12.0  # K_sec at reference_force_n
    stiffening_exponent: float = 1.35  # n
    reference_force_n: float = 120.0  # F_ref: the force at which K_sec is stated
    slack_mm: float = 6.0
    toe_force_n: float = 2.0  # what the suit's fabric carries at the end of the slack
    lever_arm_mm: float = 100.0  # the true r
    baseline_mm: float = 30.0  # x0: straight at neutral ankle, before migration, from power-up
    hysteresis_eta: float = 0.07
    hysteresis_mm: float = 1.0
    sheath_friction: float = 0.20  # kinetic friction, a fraction of the tension
    sheath_stiction: float = 1.3  # static over kinetic friction
    sheath_stiffness_n_per_mm: float = 55.0  # the cable's stiffness inside the sheath
    lost_motion_mm: float = 1.75  # free play from the pulley to the suit, backlash included
    migration_final_mm: float = 4.0
    migration_force_n: float = 100.0
    migration_tau_s: float = 1.2  # at migration_force_n: ~95 % after 8-10 stances at peak

    @property
    def reference_stretch_mm(self) -> float:
        """u_ref: the stretch beyond the slack at which the suit carries ``reference_force_n``."""
        return self.reference_force_n / self.secant_stiffness_n_per_mm

    def suit_force(self, stretch_mm: float, hysteresis: float = 0.0) -> float:
        """F(s) of the suit, N, for a stretch beyond the straight cable (item 2 above)."""
        if stretch_mm <= 0.0:
            return 0.0
        if stretch_mm < self.slack_mm:
            u = stretch_mm / self.slack_mm
            return self.toe_force_n * u * u
        u = (stretch_mm - self.slack_mm) / self.reference_stretch_mm
        stiff = self.reference_force_n * u**self.stiffening_exponent
        return self.toe_force_n + stiff * (1.0 + self.hysteresis_eta * hysteresis)

    def stretch_for_force(self, force_n: float) -> float:
        """``suit_force``'s inverse without hysteresis: the stretch that carries ``force_n``."""
        if force_n <= 0.0:
            return 0.0
        if force_n <= self.toe_force_n:
            return self.slack_mm * math.sqrt(force_n / self.toe_force_n)
        u = ((force_n - self.toe_force_n) / self.reference_force_n) ** (
            1.0 / self.stiffening_exponent
        )
        return self.slack_mm + u * self.reference_stretch_mm


@dataclass(slots=True)
class CableState:
    """The cable's state after a step (built every millisecond)."""

    force_n: float = 0.0  # at the heel load cell
    motor_tension_n: float = 0.0  # at the pulley
    hysteresis: float = 0.0  # h in [-1, 1]
    migration_mm: float = 0.0
    stretch_mm: float = 0.0  # beyond the straight cable
    exit_mm: float = 0.0  # x_e: the cable's retraction at the sheath's exit


def taut_position(p: CableParams, theta_df_deg: float, migration_mm: float) -> float:
    """Where the cable is just straight (no force yet), mm of retraction."""
    return p.baseline_mm + migration_mm - p.lever_arm_mm * theta_df_deg * DEG


def step_cable(
    p: CableParams,
    s: CableState,
    dt: float,
    retraction_mm: float,
    theta_df_deg: float,
) -> CableState:
    """The cable after ``dt`` with the pulley at ``retraction_mm`` and the ankle at
    ``theta_df_deg``; the sheath's band uses the last step's force (1 ms behind)."""
    half_play = 0.5 * p.lost_motion_mm
    kinetic = p.sheath_friction * s.force_n
    static = kinetic * p.sheath_stiction
    k_sheath = p.sheath_stiffness_n_per_mm
    x_e = s.exit_mm
    lead = retraction_mm - x_e
    if lead > half_play + static / k_sheath:
        x_e = retraction_mm - half_play - kinetic / k_sheath  # slips, pulled in
    elif lead < -half_play - static / k_sheath:
        x_e = retraction_mm + half_play + kinetic / k_sheath  # slips, paid out
    # taut_position, inlined (this runs twice a millisecond)
    taut = p.baseline_mm + s.migration_mm - p.lever_arm_mm * theta_df_deg * DEG
    stretch = x_e - taut
    d_stretch = stretch - s.stretch_mm
    h = s.hysteresis
    if d_stretch > 0.0:
        h += d_stretch / p.hysteresis_mm * (1.0 - h)
        h = 1.0 if h > 1.0 else h
    elif d_stretch < 0.0:
        h += d_stretch / p.hysteresis_mm * (1.0 + h)
        h = -1.0 if h < -1.0 else h
    force = p.suit_force(stretch, h)
    lead = retraction_mm - x_e
    if lead > half_play:
        held = k_sheath * (lead - half_play)
    else:
        held = k_sheath * (lead + half_play if lead + half_play < 0.0 else 0.0)
    limit = p.sheath_stiction * p.sheath_friction * force
    held = limit if held > limit else -limit if held < -limit else held
    motor_tension = force + held if force + held > 0.0 else 0.0
    m = s.migration_mm
    m += (p.migration_final_mm - m) * force / (p.migration_force_n * p.migration_tau_s) * dt
    return CableState(force, motor_tension, h, m, stretch, x_e)

"""Quasi-slack control in swing (Eqs. 8-9).

In swing the cable should carry almost no force, but paying out more cable than needed costs
time at the next foot contact. The slack set point is therefore adjusted once per cycle so that
the largest swing force approaches a small target (3 N). In retraction coordinates
(``firmware_py.params``; the paper's ``L`` is a tendon length, which winding shortens, hence the
minus sign)::

    x_swing[n+1] = x_swing[n] - (F_swing,max[n] - 3) / K_all            (Eq. 8)

and the drive, in velocity mode, follows it by PI control with damping injection::

    V_swing = Kp e + Ki integral(e dt, from the cycle start) - Kd dx/dt,  e = x_swing - x   (Eq. 9)

The integral is reset at the start of every swing (t0 of Eq. 9 is the cycle's start).

Eq. 8 acts once a stride, on the last swing's peak; within a swing nothing answers a cable
that goes taut (a longer step, a foot dorsiflexed earlier than the last), and at K_all = 12.5
N/mm one millimetre of the ankle's stride-to-stride spread is 12 N. So a force above the target
is also fed back as it happens, through the stance loop's own admittance (Eq. 10 with F_des at
the target: ``-(F - 3) / B``, the gain whose phase margin the identification set), and only
above the target, so that a slack cable is left to Eq. 9.
"""

from __future__ import annotations

from firmware_py.params import SwingParams


class SwingController:
    """Eqs. 8-9 for one leg."""

    def __init__(
        self,
        params: SwingParams,
        k_all: float,
        set_point_mm: float = 0.0,
        admittance_b: float = float("inf"),
    ) -> None:
        self.params = params
        self.k_all = k_all
        self.force_gain = 1.0 / admittance_b  # mm/s per N above the target (Eq. 10's 1/B)
        self.set_point_mm = set_point_mm  # x_swing[n]
        self.max_force_n = 0.0  # F_swing,max of the swing in progress
        self._integral = 0.0  # mm s

    def begin_swing(self) -> None:
        """FootOff: a new cycle's swing starts; reset the integral and the force monitor."""
        self._integral = 0.0
        self.max_force_n = 0.0

    def end_swing(self) -> float:
        """FootContact: update the set point from the finished swing's peak force (Eq. 8)."""
        p = self.params
        step = -(self.max_force_n - p.target_max_force) / self.k_all
        step = max(-p.max_step_mm, min(p.max_step_mm, step))
        self.set_point_mm += step
        return self.set_point_mm

    def step(
        self,
        dt: float,
        retraction: float,
        retraction_rate: float,
        force: float,
        taut_mm: float = 0.0,
        taut_rate_mm_s: float = 0.0,
        damping_rate_mm_s: float | None = None,
    ) -> float:
        """One control period: retraction speed command, mm/s (Eq. 9).

        The paper's L_swing is a tendon *length* (Eq. 6): held constant, the cable keeps the
        same slack whatever the ankle does, and the motor follows the ankle. So the set point is
        kept relative to where the tendon model puts the taut cable now (``taut_mm``, with the
        suit's migration of Eq. 7), and that point's motion (``taut_rate_mm_s``, the kinematic
        term of Eq. 12) is fed forward; the PI with damping injection acts on what is left.
        With no taut point given (0, 0) this is Eq. 9 on the motor position itself.
        ``damping_rate_mm_s``, where given, is the taut point's rate the damping acts against
        (a smoother estimate of it than the feedforward's; default: the same).
        """
        p = self.params
        self.max_force_n = max(self.max_force_n, force)
        error = taut_mm + self.set_point_mm - retraction
        self._integral += error * dt
        damping_rate = taut_rate_mm_s if damping_rate_mm_s is None else damping_rate_mm_s
        excess = force - p.target_max_force
        return (
            taut_rate_mm_s
            + p.kp * error
            + p.ki * self._integral
            - p.kd * (retraction_rate - damping_rate)
            - (self.force_gain * excess if excess > 0.0 else 0.0)
        )

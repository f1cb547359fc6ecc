"""The dual-Gaussian assistance profile over shank angle (Eq. 1) and its time derivative (Eq. 13).

Eq. 1 joins two half-Gaussians at their common peak ``mu``: the rising half (``sigma1``) for
``theta <= mu``, the falling half (``sigma2``) above. Both halves equal ``A`` at ``mu``, so the
profile is continuous there and so is its slope (zero). The paper writes the profile on
``theta_FC < theta < theta_FO``; with ``sigma = (theta_MDF - theta_FC) / 4`` (Eqs. 2-3) the force at
those ends is already ``A exp(-8)`` (0.03 % of A), so the halves are evaluated on the whole axis
and the stance/swing gating is left to the caller. That keeps the force continuous when the shank
angle runs past the last stride's range, as it does under a backward belt perturbation.

The hot path runs at 1 kHz for both legs: ``math.exp`` on floats, not numpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class GaussianProfile:
    """The profile's shape parameters, deg (A is kept apart: it is fixed, the shape adapts)."""

    mu: float
    sigma1: float
    sigma2: float

    def sigma_at(self, theta: float) -> float:
        """sigma1 on the rising side (theta <= mu), sigma2 on the falling side (Eq. 1)."""
        return self.sigma1 if theta <= self.mu else self.sigma2


def desired_force(theta: float, amplitude: float, profile: GaussianProfile) -> float:
    """F_des(theta) of Eq. 1, in the unit of ``amplitude``."""
    sigma = profile.sigma_at(theta)
    d = theta - profile.mu
    return amplitude * math.exp(-(d * d) / (2.0 * sigma * sigma))


def desired_force_and_rate(
    theta: float, theta_rate: float, amplitude: float, profile: GaussianProfile
) -> tuple[float, float]:
    """(F_des, dF_des/dt): Eq. 1 and Eq. 13, the chain rule along the measured shank rate."""
    sigma = profile.sigma_at(theta)
    d = theta - profile.mu
    s2 = sigma * sigma
    force = amplitude * math.exp(-(d * d) / (2.0 * s2))
    return force, force * (-d / s2) * theta_rate


@dataclass(frozen=True, slots=True)
class FallInTime:
    """The refined estimator's falling half in time (``EstimatorParams.fall_time_divisor``):
    from ``t_peak``, when the shank reached mu in this stance, a half-Gaussian in time of width
    ``sigma_s``. Where the shank stops turning past mu (running's late stance), the angle's
    half stays near the peak while the moment falls to the toe-off: the lower of the two
    halves is given. (Holding the angle's half at the shank's furthest angle since the peak,
    so that a wavering shank cannot raise the force again, was tried: r fell from 0.92 to 0.85
    for a runner, and the rig tracked no better.)"""

    t_peak: float
    sigma_s: float


def desired_force_and_rate_with_fall(
    theta: float,
    theta_rate: float,
    t: float,
    amplitude: float,
    profile: GaussianProfile,
    fall: FallInTime | None,
) -> tuple[float, float]:
    """(F_des, dF_des/dt): Eqs. 1 and 13, or, past the peak and where it is lower, the
    falling half in time with its own time derivative."""
    force, rate = desired_force_and_rate(theta, theta_rate, amplitude, profile)
    if fall is None or t <= fall.t_peak:
        return force, rate
    d = t - fall.t_peak
    s2 = fall.sigma_s * fall.sigma_s
    in_time = amplitude * math.exp(-(d * d) / (2.0 * s2))
    if in_time >= force:
        return force, rate
    return in_time, in_time * (-d / s2)

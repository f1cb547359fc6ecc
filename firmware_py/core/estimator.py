"""Stride-wise estimation of the profile parameters from IMU data only (Eqs. 2-3).

Data File S2, lines 7-20: during stance the shank and dorsiflexion angles fill two windows; at
FootOff, once per cycle, the shank angle at the maximum dorsiflexion (``theta_MDF``) is the new
peak ``mu`` and the rising and falling widths follow Eqs. 2-3::

    sigma1 = (theta_MDF - theta_FC) / 4        (Eq. 2)
    sigma2 = (theta_FO - theta_MDF) / 4        (Eq. 3)

The parameters move towards these targets with a gain of 0.3; a stride whose deltas are not
"normal" (outside configurable bounds, or targets that are not a rise then a fall) keeps the
previous parameters. The new parameters are put in force at the next FootContact (Fig. 4).
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_py.core.profile import GaussianProfile
from firmware_py.params import EstimatorParams, ProfileParams


@dataclass(frozen=True, slots=True)
class StanceWindow:
    """One stance's shank angles and dorsiflexion angles, with the event shank angles."""

    theta_fc: float
    theta_fo: float
    shank: tuple[float, ...]
    dorsiflexion: tuple[float, ...]
    # the samples' times and the events', for a peak placed in the stance's time (the refined
    # estimator); empty where only the angles are known
    times: tuple[float, ...] = ()
    t_fc: float = 0.0
    t_fo: float = 0.0

    def shank_at_stance_fraction(self, fraction: float) -> float:
        """The shank angle at ``fraction`` of the stance's duration (FootContact to FootOff),
        interpolated between the samples around it."""
        t = self.t_fc + fraction * (self.t_fo - self.t_fc)
        times, shank = self.times, self.shank
        if t <= times[0]:
            return shank[0]
        for i in range(1, len(times)):
            if times[i] >= t:
                u = (t - times[i - 1]) / (times[i] - times[i - 1])
                return shank[i - 1] + u * (shank[i] - shank[i - 1])
        return shank[-1]

    def theta_mdf(self, smoothing: int = 1, tie_tolerance: float = 0.0) -> float:
        """Shank angle at the maximum dorsiflexion (Data File S2 line 11).

        In walking the dorsiflexion angle has a long mid-stance plateau: at 1.3 m/s level its
        loading-response bump and its push-off peak differ by half a degree (Koelewijn 2019), so
        IMU noise alone could move the maximum from one to the other. Two guards, both off at
        their neutral values: a centred moving average over ``smoothing`` samples before the
        search, and, among the local maxima within ``tie_tolerance`` deg of the maximum, the
        *last* one -- the ankle's reversal into push-off, where the plantarflexion moment peaks
        (the paper's rationale for Eqs. 2-3).
        """
        df = _moving_average(self.dorsiflexion, smoothing)
        floor = max(df) - tie_tolerance
        last = len(df) - 1
        peaks = [
            i
            for i, v in enumerate(df)
            if v >= floor and (i == 0 or v >= df[i - 1]) and (i == last or v >= df[i + 1])
        ]
        return self.shank[peaks[-1]]


def _moving_average(values: tuple[float, ...], width: int) -> list[float]:
    """Centred moving average, shrinking at the ends so the output has the input's length."""
    half = max(0, width // 2)
    n = len(values)
    out = []
    for i in range(n):
        lo, hi = max(0, i - half), min(n, i + half + 1)
        out.append(sum(values[lo:hi]) / (hi - lo))
    return out


@dataclass(frozen=True, slots=True)
class StrideEstimate:
    """What one FootOff's estimation did."""

    theta_fc: float
    theta_fo: float
    theta_mdf: float
    previous: GaussianProfile
    updated: GaussianProfile
    accepted: bool
    reason: str  # "" when accepted


def initial_profile(params: ProfileParams) -> GaussianProfile:
    return GaussianProfile(params.mu_initial, params.sigma1_initial, params.sigma2_initial)


def update_profile(
    previous: GaussianProfile,
    window: StanceWindow,
    params: ProfileParams,
    refined: EstimatorParams | None = None,
) -> StrideEstimate:
    """One stride's update (Data File S2 lines 11-19). ``refined``: the refined estimator's
    numbers: the peak at the shank angle ``peak_stance_fraction`` of the way through the
    stance's duration instead of at the maximum dorsiflexion, and Eqs. 2-3 with
    ``sigma1_divisor`` and ``sigma2_divisor`` in place of 4."""
    if not window.shank or len(window.shank) != len(window.dorsiflexion):
        return StrideEstimate(
            window.theta_fc,
            window.theta_fo,
            float("nan"),
            previous,
            previous,
            False,
            "empty stance window",
        )
    divisor1, divisor2 = 4.0, 4.0  # Eqs. 2-3 as printed
    if refined is not None and window.times:
        theta_mdf = window.shank_at_stance_fraction(refined.peak_stance_fraction)
        divisor1, divisor2 = refined.sigma1_divisor, refined.sigma2_divisor
    else:
        theta_mdf = window.theta_mdf(params.mdf_smoothing_samples, params.mdf_tie_tolerance_deg)
    sigma1_target = _narrowest((theta_mdf - window.theta_fc) / divisor1, params)  # Eq. 2
    sigma2_target = _narrowest((window.theta_fo - theta_mdf) / divisor2, params)  # Eq. 3
    d_sigma1 = sigma1_target - previous.sigma1
    d_sigma2 = sigma2_target - previous.sigma2
    d_mu = theta_mdf - previous.mu
    reason = _abnormal(sigma1_target, sigma2_target, d_sigma1, d_sigma2, d_mu, params)
    if reason:
        return StrideEstimate(
            window.theta_fc, window.theta_fo, theta_mdf, previous, previous, False, reason
        )
    g = params.update_gain
    updated = GaussianProfile(
        mu=previous.mu + g * d_mu,
        sigma1=previous.sigma1 + g * d_sigma1,
        sigma2=previous.sigma2 + g * d_sigma2,
    )
    return StrideEstimate(window.theta_fc, window.theta_fo, theta_mdf, previous, updated, True, "")


def _narrowest(sigma: float, params: ProfileParams) -> float:
    """A half that is short but real (the window rises and falls) is held at ``min_sigma``
    rather than dropping the stride: in running the shank turns only a few degrees between the
    maximum dorsiflexion and the foot-off event, and mu must still converge."""
    return params.min_sigma if 0.0 < sigma < params.min_sigma else sigma


def _abnormal(
    sigma1: float,
    sigma2: float,
    d_sigma1: float,
    d_sigma2: float,
    d_mu: float,
    params: ProfileParams,
) -> str:
    """Why a stride's targets are not "normal" (Data File S2 line 15), or "" when they are."""
    for name, value in (("sigma1", sigma1), ("sigma2", sigma2)):
        if not params.min_sigma <= value <= params.max_sigma:
            return f"{name} target {value:.2f} deg outside [{params.min_sigma}, {params.max_sigma}]"
    for name, delta in (("sigma1", d_sigma1), ("sigma2", d_sigma2)):
        if abs(delta) > params.max_delta_sigma:
            return f"delta {name} {delta:+.2f} deg beyond +-{params.max_delta_sigma}"
    if abs(d_mu) > params.max_delta_mu:
        return f"delta mu {d_mu:+.2f} deg beyond +-{params.max_delta_mu}"
    return ""

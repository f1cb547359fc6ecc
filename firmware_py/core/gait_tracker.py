"""One leg's IMU-rate processing: Data File S2, child thread 1, as a pure step.

Per IMU sample (100 Hz): detect gait events, fill the stance windows, and at FootOff estimate the
next profile parameters (Eqs. 2-3). The estimate is put in force at the next FootContact
(Fig. 4: parameters "are transmitted to the second part at the start of the foot contact event").

Events are confirmed a few samples after their extremum, so the tracker keeps the samples since
the last FootOff and cuts the stance window at the refined event times, not at the confirmations.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from firmware_py.core.angles import LegKinematics
from firmware_py.core.estimator import (
    StanceWindow,
    StrideEstimate,
    initial_profile,
    update_profile,
)
from firmware_py.core.gait_events import (
    FOOT_CONTACT,
    STANCE,
    GaitEvent,
    GaitEventDetector,
    GaitPhase,
)
from firmware_py.core.gait_events_refined import RefinedEventDetector
from firmware_py.core.profile import (
    FallInTime,
    GaussianProfile,
    desired_force_and_rate_with_fall,
)
from firmware_py.params import EstimatorParams, GaitEventParams, ProfileParams

#: Samples kept at most (10 s at 100 Hz): a leg standing still does not grow the buffer.
MAX_BUFFERED_SAMPLES = 1000


@dataclass(frozen=True, slots=True)
class StrideRecord:
    """One stance of one leg, as the replay and the run metrics report it."""

    index: int
    t_foot_contact: float
    t_foot_off: float
    theta_fc: float
    theta_fo: float
    theta_mdf: float
    profile: GaussianProfile  # parameters in force during this stride
    estimate: StrideEstimate  # the update this stride produced (used from the next one)


class GaitTracker:
    """Events, stance windows and the stride-wise profile estimate of one leg."""

    def __init__(
        self,
        profile_params: ProfileParams | None = None,
        event_params: GaitEventParams | None = None,
        estimator: EstimatorParams | None = None,
    ) -> None:
        """``estimator``: the paper's (default) or the refined one (``EstimatorParams``)."""
        self.profile_params = profile_params or ProfileParams()
        self.estimator = estimator or EstimatorParams()
        self.detector: GaitEventDetector = (
            RefinedEventDetector(event_params, self.estimator)
            if self.estimator.refined
            else GaitEventDetector(event_params)
        )
        self.estimated = initial_profile(self.profile_params)  # G(n), latest estimate
        self.in_force = self.estimated  # the profile the controller uses this stride
        self.strides: list[StrideRecord] = []
        self.last_contact: GaitEvent | None = None
        self.latest: LegKinematics | None = None
        self._samples: deque[LegKinematics] = deque(maxlen=MAX_BUFFERED_SAMPLES)
        self._stride_profile = self.in_force
        # the refined estimator's falling half in time: when the shank reached mu in this
        # stance, and the last stride's time from there to its foot-off
        self._t_peak: float | None = None
        self._last_fall_s: float | None = None
        self._fall: FallInTime | None = None  # set once per stance, read at 1 kHz

    @property
    def phase(self) -> GaitPhase:
        return self.detector.phase

    @property
    def in_stance(self) -> bool:
        return self.detector.phase is STANCE

    def step(self, kin: LegKinematics) -> GaitEvent | None:
        """Feed one IMU sample; returns the gait event it confirmed, if any."""
        self.latest = kin
        self._samples.append(kin)
        if self._t_peak is None and self.in_stance and kin.shank_angle >= self.in_force.mu:
            self._t_peak = kin.t
            if self.estimator.refined and self._last_fall_s:
                sigma_s = self._last_fall_s / self.estimator.fall_time_divisor
                self._fall = FallInTime(kin.t, sigma_s)
        event = self.detector.step(kin)
        if event is None:
            return None
        if event.kind is FOOT_CONTACT:
            self._on_foot_contact(event)
        else:
            self._on_foot_off(event)
        return event

    def fall_in_time(self) -> FallInTime | None:
        """The refined estimator's falling half in time for this stance, once the shank has
        reached mu (None: the paper's estimator, or not yet, or no stride before)."""
        return self._fall

    def desired_force_and_rate(
        self, t: float, theta: float, theta_rate: float, amplitude: float
    ) -> tuple[float, float]:
        """F_des and its time derivative with the profile in force (Eqs. 1 and 13), and the
        refined estimator's falling half in time where it applies."""
        return desired_force_and_rate_with_fall(
            theta, theta_rate, t, amplitude, self.in_force, self._fall
        )

    def _on_foot_contact(self, event: GaitEvent) -> None:
        self.last_contact = event
        self._t_peak = self._fall = None
        self.in_force = self.estimated
        self._stride_profile = self.in_force
        while self._samples and self._samples[0].t < event.t:
            self._samples.popleft()

    def _on_foot_off(self, event: GaitEvent) -> None:
        contact = self.last_contact
        refined = getattr(self.detector, "refined_contact", None)
        if contact is not None and refined is not None:
            # the refined estimator: the stance as the ground had it, from the impact's onset
            contact = GaitEvent(FOOT_CONTACT, refined[0], contact.t_detected, refined[1])
        if self._t_peak is not None and event.t > self._t_peak:
            self._last_fall_s = event.t - self._t_peak
        self._t_peak = self._fall = None
        start = contact.t if contact is not None else float("-inf")
        stance = [s for s in self._samples if start <= s.t <= event.t]
        while self._samples and self._samples[0].t <= event.t:
            self._samples.popleft()
        if contact is None or not stance:
            return  # a foot-off with no contact before it (start-up): nothing to estimate
        window = StanceWindow(
            theta_fc=contact.shank_angle,
            theta_fo=event.shank_angle,
            shank=tuple(s.shank_angle for s in stance),
            dorsiflexion=tuple(s.dorsiflexion for s in stance),
            times=tuple(s.t for s in stance),
            t_fc=contact.t,
            t_fo=event.t,
        )
        refined = self.estimator if self.estimator.refined else None
        estimate = update_profile(self.estimated, window, self.profile_params, refined)
        self.estimated = estimate.updated
        self.strides.append(
            StrideRecord(
                index=len(self.strides),
                t_foot_contact=contact.t,
                t_foot_off=event.t,
                theta_fc=window.theta_fc,
                theta_fo=window.theta_fo,
                theta_mdf=estimate.theta_mdf,
                profile=self._stride_profile,
                estimate=estimate,
            )
        )
        self.last_contact = None

"""Gait events timed closer to the force plate's (issue 14): the paper's detector, refined.

The paper's events (``firmware_py.core.gait_events``) are features of the foot's rotation that
*precede* the ground events they stand for, by an amount that depends on the gait. Measured on
the mean cycles of ``../shared/gait`` (``jobs/replay_score.py``):

* the maximum foot pitch comes 1-5 % of the stride before the heel strike (5 % in slow
  walking: the forefoot rises early and the foot hangs in terminal swing). The heel strike is
  where the ground stops the foot's rotation: the foot pitch's angular acceleration has a
  strong forefoot-down minimum there (-1.2 to +2.1 % of the stride from the heel strike on the
  mean curves, walking, slopes and running), and the impact's onset, the moment that
  acceleration first reaches ``fc_onset_fraction`` (0.8) of its minimum, lands closer still;
* the minimum foot pitch rate comes 1 % before the toe-off in walking but 5-7 % in running,
  where the foot keeps rolling off the ground after its fastest roll. The toe-off is where the
  roll has slowed to ``fo_recovery_fraction`` of its fastest (0.88).

Both fractions and the window were chosen on the development recordings only (koelewijn2019
level and incline, vanderzee2022 0.9 and 2.0 m/s, hamner2013 subject01 at both speeds) with
``jobs/replay_score.py``; the others are held out (koelewijn2019 decline, vanderzee2022 0.7 and
1.6 m/s, hamner2013 subject02): see the README for both sets' figures.

So ``RefinedEventDetector`` finds each event as the paper's detector does (the same extremum,
the same gates and hysteresis: no stride is found or lost that the paper's would not, and the
leg controller's stance and swing switch at the paper's moments), and times it for the
estimator at the refined moment (the refined estimator's third part, its peak at 78 % of the
stance's duration, is ``EstimatorParams.peak_stance_fraction`` in ``core/estimator.py``):

* **FootContact**: confirmed as the paper's (the stance begins there); the detector keeps
  reading the foot's angular acceleration (from consecutive gyroscope samples) for
  ``fc_refine_window_s`` (80 ms) after the maximum, then gives the contact's time at the
  impact's onset within that window (``refined_contact``), which the tracker takes for the
  stance's start when the stance ends;
* **FootOff**: confirmed as the paper's (the rate back up by its hysteresis), reported at the
  moment the rate crossed ``fo_recovery_fraction`` of its minimum on the way back, interpolated
  between the two samples around it.

Still from the IMUs alone and without an activity classifier: every threshold is relative to
the stride's own extremum.
"""

from __future__ import annotations

import itertools
from collections import deque

from firmware_py.core.angles import LegKinematics
from firmware_py.core.gait_events import (
    FOOT_CONTACT,
    FOOT_OFF,
    GaitEvent,
    GaitEventDetector,
)
from firmware_py.params import EstimatorParams, GaitEventParams

#: samples kept for the refinements: the window after a maximum and a push-off's roll
HISTORY_SAMPLES = 64


class RefinedEventDetector(GaitEventDetector):
    """The paper's detector, its events also timed at the refined moments (module docstring).

    The control's timing is the paper's: the stance begins when the paper's detector confirms
    the contact, and the foot-off is confirmed when the paper's is, so the leg controller
    switches as it always has, and the detector's own state (its gates, its last event) is
    the paper's, so it finds exactly the paper's strides. What is refined is the events'
    *times* the estimator uses: the contact's (``refined_contact``, known
    ``fc_refine_window_s`` after the maximum) and the foot-off's (the event's ``t``)."""

    def __init__(
        self, params: GaitEventParams | None = None, refined: EstimatorParams | None = None
    ) -> None:
        super().__init__(params)
        self.refined = refined or EstimatorParams(method="refined")
        self._history: deque[LegKinematics] = deque(maxlen=HISTORY_SAMPLES)
        self._contact_from: float | None = None  # the paper's contact, while the impact is sought
        #: (time, shank angle) of this stance's contact at the impact's onset; None until found
        self.refined_contact: tuple[float, float] | None = None

    def reset(self) -> None:
        self.__init__(self.params, self.refined)

    def step(self, kin: LegKinematics) -> GaitEvent | None:
        self._history.append(kin)
        event = super().step(kin)
        pending = self._contact_from
        if pending is not None and (
            kin.t - pending >= self.refined.fc_refine_window_s
            or (event is not None and event.kind is FOOT_OFF)
        ):
            self._find_impact(pending)
        if event is None:
            return None
        if event.kind is FOOT_CONTACT:
            self._contact_from, self.refined_contact = event.t, None
            return event
        return self._refined_foot_off(event)

    # -- FootContact: the impact's onset in the foot's angular acceleration ---------------------
    def _find_impact(self, since: float) -> None:
        """Back from the acceleration's minimum since the maximum foot pitch to where it first
        reached ``fc_onset_fraction`` of it, interpolated between the two values around it."""
        self._contact_from = None
        samples = [s for s in self._history if s.t >= since - 1e-9]
        accelerations = [
            ((b.foot_rate - a.foot_rate) / (b.t - a.t), 0.5 * (a.t + b.t))
            for a, b in itertools.pairwise(samples)
            if b.t > a.t
        ]
        if not accelerations:
            return
        i = min(range(len(accelerations)), key=lambda k: accelerations[k][0])
        level = self.refined.fc_onset_fraction * accelerations[i][0]
        j = i
        while j > 0 and accelerations[j - 1][0] <= level:
            j -= 1
        t = accelerations[j][1]
        if j > 0:
            (before, t_before), (at, t_at) = accelerations[j - 1], accelerations[j]
            u = (level - before) / (at - before) if at != before else 0.0
            t = t_before + u * (t_at - t_before)
        self.refined_contact = (t, _shank_at(self._history, t))

    # -- FootOff: the roll slowed to a share of its fastest ------------------------------------
    def _refined_foot_off(self, event: GaitEvent) -> GaitEvent:
        fraction = self.refined.fo_recovery_fraction
        samples = [s for s in self._history if s.t >= event.t - 0.5 * self._dt]
        if not samples:
            return event
        fastest = min(s.foot_rate for s in samples)
        level = fraction * fastest
        start = min(range(len(samples)), key=lambda k: samples[k].foot_rate)
        for a, b in itertools.pairwise(samples[start:]):
            if a.foot_rate < level <= b.foot_rate:
                u = (level - a.foot_rate) / (b.foot_rate - a.foot_rate)
                t = a.t + u * (b.t - a.t)
                shank = a.shank_angle + u * (b.shank_angle - a.shank_angle)
                return GaitEvent(FOOT_OFF, t, event.t_detected, shank)
        return event


def _shank_at(samples: deque[LegKinematics], t: float) -> float:
    """The shank angle at ``t``, interpolated between the samples around it."""
    previous = None
    for s in samples:
        if s.t >= t:
            if previous is None or s.t == previous.t:
                return s.shank_angle
            u = (t - previous.t) / (s.t - previous.t)
            return previous.shank_angle + u * (s.shank_angle - previous.shank_angle)
        previous = s
    return samples[-1].shank_angle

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
the same gates and hysteresis: no stride is found or lost that the paper's would not), and
reports it at the refined moment:

* **FootContact**: after the foot-pitch maximum is confirmed, the detector keeps reading the
  foot's angular acceleration (from consecutive gyroscope samples) for ``fc_refine_window_s``
  (80 ms) after the maximum, then confirms the contact at the impact's onset within that
  window. The window is short on purpose: until the contact is confirmed the leg is in swing
  (the profile gives no force), and in running, whose stance lasts 0.3 s, a 150 ms window cost
  the profile's correlation with the moment 0.93 -> 0.79;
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
    EventKind,
    GaitEvent,
    GaitEventDetector,
    GaitPhase,
)
from firmware_py.params import GaitEventParams

#: samples kept for the refinements: the window after a maximum and a push-off's roll
HISTORY_SAMPLES = 64


class RefinedEventDetector(GaitEventDetector):
    """The paper's detector, its events reported at the refined moments (module docstring)."""

    def __init__(self, params: GaitEventParams | None = None) -> None:
        super().__init__(params)
        self._history: deque[LegKinematics] = deque(maxlen=HISTORY_SAMPLES)
        self._contact_from: float | None = None  # the confirmed maximum's time, while refining

    def reset(self) -> None:
        self.__init__(self.params)

    def step(self, kin: LegKinematics) -> GaitEvent | None:
        self._history.append(kin)
        if self._contact_from is not None:
            self._prev = kin
            return self._refine_contact(kin)
        event = super().step(kin)
        if event is None:
            return None
        if event.kind is EventKind.FOOT_CONTACT:
            # the maximum is confirmed: the contact itself is still to come (or just came)
            self.phase = GaitPhase.SWING
            self._contact_from = event.t
            return self._refine_contact(kin)
        return self._refined_foot_off(event)

    # -- FootContact: the foot's angular acceleration at its minimum ---------------------------
    def _refine_contact(self, kin: LegKinematics) -> GaitEvent | None:
        p = self.params
        since = self._contact_from
        assert since is not None
        samples = [s for s in self._history if s.t >= since - 1e-9]
        accelerations = [
            ((b.foot_rate - a.foot_rate) / (b.t - a.t), 0.5 * (a.t + b.t), a, b)
            for a, b in itertools.pairwise(samples)
            if b.t > a.t
        ]
        if not accelerations:
            return None
        if kin.t - since < p.fc_refine_window_s:
            return None
        i = min(range(len(accelerations)), key=lambda k: accelerations[k][0])
        return self._confirm_contact(accelerations, i, kin)

    def _confirm_contact(self, accelerations: list, i: int, kin: LegKinematics) -> GaitEvent:
        """The impact's onset: back from the acceleration's minimum to where it first reached
        ``fc_onset_fraction`` of it, interpolated between the two values around it."""
        level = self.params.fc_onset_fraction * accelerations[i][0]
        j = i
        while j > 0 and accelerations[j - 1][0] <= level:
            j -= 1
        t = accelerations[j][1]
        if j > 0:
            (before, t_before, _, _), (at, t_at, _, _) = accelerations[j - 1], accelerations[j]
            u = (level - before) / (at - before) if at != before else 0.0
            t = t_before + u * (t_at - t_before)
        shank = _shank_at(self._history, t)
        self._contact_from = None
        self.phase = GaitPhase.STANCE
        self._last_event_t = t
        self._contact_shank = shank
        return GaitEvent(EventKind.FOOT_CONTACT, t, kin.t, shank)

    # -- FootOff: the roll slowed to a share of its fastest ------------------------------------
    def _refined_foot_off(self, event: GaitEvent) -> GaitEvent:
        fraction = self.params.fo_recovery_fraction
        samples = [s for s in self._history if s.t >= event.t - 0.5 * self._dt]
        if not samples:
            return event
        fastest = min(s.foot_rate for s in samples)
        level = fraction * fastest
        start = min(range(len(samples)), key=lambda k: samples[k].foot_rate)
        for a, b in zip(samples[start:], samples[start + 1 :], strict=False):
            if a.foot_rate < level <= b.foot_rate:
                u = (level - a.foot_rate) / (b.foot_rate - a.foot_rate)
                t = a.t + u * (b.t - a.t)
                shank = a.shank_angle + u * (b.shank_angle - a.shank_angle)
                self._last_event_t = t
                return GaitEvent(EventKind.FOOT_OFF, t, event.t_detected, shank)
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

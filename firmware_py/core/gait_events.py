"""Gait events from the foot IMU (Data File S2, lines 8-30; the paper's ref. [12]).

* **FootContact** is the maximum of the foot pitch angle (forefoot highest, end of swing);
* **FootOff** is the minimum of the foot pitch angular velocity (the push-off roll of the foot).

Both are found online by an extremum-seeking peak detector: in the state that precedes the
event, the detector follows the running extremum of its signal and *confirms* it once the signal
has moved back from it by a hysteresis. The hysteresis makes it immune to sensor noise smaller
than that margin; nothing depends on the stride's duration, so strides shortened or stretched by
a belt perturbation, walking, running and ramps are all handled the same way, with no activity
classification. Gates that follow from the events' biomechanics reject look-alikes:

* a foot-contact maximum must stand well above the swing's lowest pitch (the foot swung through),
  not earlier than ``min_swing_s`` after foot-off;
* a foot-off minimum must be a real push-off rate, taken while the heel is up (pitch below
  flat), which tells it from the foot slap just after contact (pitch still forefoot-up), and not
  earlier than ``min_stance_s`` after contact.

A local extremum that fails a gate is dropped and the search starts again from the current
sample. The event time is refined between samples by a parabola through the extremum and its two
neighbours; the shank angle at the event is interpolated at that time.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from firmware_py.core.angles import LegKinematics
from firmware_py.params import GaitEventParams


class GaitPhase(enum.Enum):
    """S_pha of Data File S2: the last event seen."""

    STANCE = "stance"  # after FootContact
    SWING = "swing"  # after FootOff


class EventKind(enum.Enum):
    FOOT_CONTACT = "foot_contact"
    FOOT_OFF = "foot_off"


# as module constants too, read on every sample: on CPython 3.11 a member read from its
# class costs 30 times as much (``firmware_py.core.supervisor`` says why)
STANCE = GaitPhase.STANCE
SWING = GaitPhase.SWING
FOOT_CONTACT = EventKind.FOOT_CONTACT
FOOT_OFF = EventKind.FOOT_OFF


@dataclass(frozen=True, slots=True)
class GaitEvent:
    kind: EventKind
    t: float  # time of the extremum, s (refined between samples)
    t_detected: float  # time of the sample that confirmed it, s
    shank_angle: float  # theta_FC or theta_FO, deg


@dataclass(slots=True)
class _Extremum:
    """Running extremum of one signal, with what the parabolic refinement needs."""

    value: float
    t: float
    shank: float
    before: float  # signal one sample before the extremum
    before_shank: float
    after: float | None = None  # signal one sample after (None until seen)
    after_shank: float = 0.0


def _parabolic_offset(before: float, peak: float, after: float) -> float:
    """Sub-sample position of a peak in (-0.5, 0.5) sample periods."""
    curvature = before - 2.0 * peak + after
    if curvature == 0.0:
        return 0.0
    return max(-0.5, min(0.5, 0.5 * (before - after) / curvature))


class GaitEventDetector:
    """Online FootContact / FootOff detector for one leg, stepped at the IMU rate."""

    def __init__(self, params: GaitEventParams | None = None) -> None:
        self.params = params or GaitEventParams()
        # Start as if in swing: the first foot-contact maximum after a real foot-off roll (or
        # after the foot was lifted from standing) opens the first stance.
        self.phase = SWING
        self._last_event_t = -1e9
        self._swing_min_pitch = float("inf")
        self._contact_shank = float("-inf")  # shank angle at the last FootContact
        self._candidate: _Extremum | None = None
        self._prev: LegKinematics | None = None
        self._dt = 0.01  # spacing of the last two samples, s

    def reset(self) -> None:
        self.__init__(self.params)

    def step(self, kin: LegKinematics) -> GaitEvent | None:
        """Feed one IMU sample; returns the event it confirms, if any."""
        prev, self._prev = self._prev, kin
        if prev is None:
            return None
        self._dt = kin.t - prev.t
        if self.phase is SWING:
            return self._seek_foot_contact(prev, kin)
        return self._seek_foot_off(prev, kin)

    # -- FootContact: maximum of the foot pitch -------------------------------------------------
    def _seek_foot_contact(self, prev: LegKinematics, kin: LegKinematics) -> GaitEvent | None:
        p = self.params
        self._swing_min_pitch = min(self._swing_min_pitch, kin.foot_pitch)
        cand = self._track(prev, kin, kin.foot_pitch, prev.foot_pitch)
        if kin.foot_pitch > cand.value - p.fc_hysteresis_deg:
            return None
        passes = (
            cand.value >= self._swing_min_pitch + p.fc_min_rise_deg
            and cand.t - self._last_event_t >= p.min_swing_s
        )
        if not passes:
            self._candidate = None
            return None
        return self._confirm(FOOT_CONTACT, cand, kin, STANCE)

    # -- FootOff: minimum of the foot pitch rate ------------------------------------------------
    def _seek_foot_off(self, prev: LegKinematics, kin: LegKinematics) -> GaitEvent | None:
        p = self.params
        heel_down = kin.foot_pitch >= p.fo_max_pitch_deg
        early = kin.shank_angle < self._contact_shank + p.fo_min_shank_travel_deg
        if (heel_down or early) and self._candidate is None:
            return None  # heel not up yet, or too early in stance: foot slap or flat foot
        cand = self._track(prev, kin, -kin.foot_rate, -prev.foot_rate)
        margin = max(p.fo_hysteresis_dps, p.fo_hysteresis_fraction * abs(cand.value))
        if -kin.foot_rate > cand.value - margin:
            return None
        passes = -cand.value <= p.fo_max_rate_dps and cand.t - self._last_event_t >= p.min_stance_s
        if not passes:
            self._candidate = None
            return None
        return self._confirm(FOOT_OFF, cand, kin, SWING)

    # -- shared ---------------------------------------------------------------------------------
    def _track(
        self, prev: LegKinematics, kin: LegKinematics, value: float, prev_value: float
    ) -> _Extremum:
        """Update the running maximum of ``value`` (callers negate to seek a minimum)."""
        cand = self._candidate
        if cand is None or value > cand.value:
            cand = _Extremum(value, kin.t, kin.shank_angle, prev_value, prev.shank_angle)
            self._candidate = cand
        elif cand.after is None:
            cand.after, cand.after_shank = value, kin.shank_angle
        return cand

    def _confirm(
        self, kind: EventKind, cand: _Extremum, kin: LegKinematics, next_phase: GaitPhase
    ) -> GaitEvent:
        t, shank = cand.t, cand.shank
        if cand.after is not None:
            offset = _parabolic_offset(cand.before, cand.value, cand.after)
            t = cand.t + offset * self._dt
            neighbour = cand.after_shank if offset > 0 else cand.before_shank
            shank = cand.shank + abs(offset) * (neighbour - cand.shank)
        self.phase = next_phase
        self._candidate = None
        self._last_event_t = t
        if next_phase is SWING:
            self._swing_min_pitch = float("inf")
        else:
            self._contact_shank = shank
        return GaitEvent(kind=kind, t=t, t_detected=kin.t, shank_angle=shank)

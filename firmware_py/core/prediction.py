"""Angles between IMU samples: 100 Hz measurements driving a 1 kHz control law.

The feedforward of Eq. 12 winds the cable by ``r dtheta_DF/dt`` every millisecond, so what it
integrates over a stance must equal ``r`` times the ankle's actual rotation, or the cable drifts
away from the force the model assumes. Holding the last IMU rate for 10 ms integrates it
half a sample late; here the angle is predicted at 1 kHz from the last rate, and the prediction
error seen at each new IMU sample is folded back into the rate over the next IMU period, so the
integrated angle follows the measurement without steps (no 1 ms velocity spikes) and without
drift. ``lead_s`` is the samples' age when they arrive (a wireless IMU's latency): the angle and
rate are predicted that far ahead, with the angular acceleration estimated from the last two
rate samples, since at foot contact the ankle's rate changes by hundreds of deg/s within the
latency and a constant-rate guess misses by millimetres of cable.

``correction_gain`` is the share of each sample's prediction error folded back (1: all of it,
the integrated angle lands on every sample). Below 1 the predictor is a complementary filter:
the rate carries the short term, the angle samples the long term (time constant
``sample_period_s / correction_gain``), and each sample's angle noise reaches the rate, and
with it the feedforward, attenuated by that share.
"""

from __future__ import annotations


class AnglePredictor:
    """One angle at the control rate, from samples of the angle and its rate."""

    def __init__(
        self, sample_period_s: float, lead_s: float = 0.0, correction_gain: float = 1.0
    ) -> None:
        if not 0.0 < correction_gain <= 1.0:
            raise ValueError("the correction gain must be in (0, 1]")
        self.sample_period_s = sample_period_s
        self._two_periods = 2.0 * sample_period_s
        self.lead_s = lead_s
        self.correction_gain = correction_gain
        self.angle = 0.0  # integrated prediction, deg
        self.rate = 0.0  # rate applied in the last control period, deg/s
        # the same without the correction: the gyroscopes' own rate, free of the angle samples'
        # noise that the correction carries (angle noise / sample period, times the gain)
        self.gyro_rate = 0.0
        self.measured_rate = 0.0
        self._t = 0.0
        self._started = False
        self._sample = (0.0, 0.0, 0.0, 0.0)  # (time it shows, angle, rate, acceleration)
        self._correction = 0.0
        self._previous: tuple[float, float] | None = None  # (t, rate) of the previous sample

    def _predict(self, t: float) -> tuple[float, float]:
        t_s, angle, rate, accel = self._sample
        h = t - t_s
        return angle + rate * h + 0.5 * accel * h * h, rate + accel * h

    def measure(self, t: float, angle: float, rate: float) -> None:
        """A new IMU sample, received at ``t``: it shows the motion of ``t - lead_s``."""
        if self._started:
            self.advance(t)  # the integration up to now, on the previous sample
        accel = 0.0
        if self.lead_s > 0.0 and self._previous is not None:
            t_prev, rate_prev = self._previous
            if t - t_prev > 0.0:
                accel = (rate - rate_prev) / (t - t_prev)
        self._previous = (t, rate)
        self._sample = (t - self.lead_s, angle, rate, accel)
        self.measured_rate = rate
        predicted, _ = self._predict(t)
        if not self._started:
            self.angle, self._t, self._started = predicted, t, True
        # the integrated angle, now at t, is pulled onto the prediction over the next IMU period
        error = predicted - self.angle
        self._correction = self.correction_gain * error / self.sample_period_s

    def advance(self, t: float) -> float:
        """The angle at control time ``t`` (never runs more than two IMU periods ahead)."""
        dt = t - self._t
        self._t = t
        if 0.0 < dt <= self._two_periods:
            # _predict's rate at min(t, the sample's time + lead + two periods), inlined: this
            # runs four times a millisecond (and ``min`` costs 70 ns a call on CPython 3.11)
            t_s, _, rate, accel = self._sample
            horizon = t_s + self.lead_s + self._two_periods
            h = (horizon if horizon < t else t) - t_s
            self.gyro_rate = rate + accel * h
            self.rate = self.gyro_rate + self._correction
            self.angle += self.rate * dt
        return self.angle

"""The sensors as the hardware delivers them: IMUs over a wireless link, heel load cells.

* **IMU** (Xsens Awinda class): sagittal pitch and pitch rate, in the sensor's frame (mounting
  sign and a mounting offset, which the controller's standing calibration removes), sampled on
  the IMU's **own** 100 Hz clock, which drifts against the controller's (up to +-200 ppm) and
  starts at an arbitrary phase. Each sample reaches the bus a latency after the motion it shows,
  with jitter, and now and then not at all (a lost radio packet). White noise on both channels,
  a gyroscope bias that wanders (a random walk), and on the shank the soft tissue's wobble after
  each heel strike: a damped oscillation of the sensor against the bone, in the angle and in its
  rate.
* **Load cell** (Futek LSB205 with its amplifier): the cable tension at the heel through the
  amplifier's first-order low-pass, with a gain error, a zero offset that drifts, and white
  noise, sampled at 1 kHz.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

NOISE_BLOCK = 1024
HISTORY_S = 0.1  # motion kept beyond the latency (the sample looked up is never older)


class NormalStream:
    """Standard normal draws, taken from the generator in blocks. A scalar draw from numpy's
    ``Generator`` costs ~0.8 us, and the sensors draw six per millisecond; a block gives the
    very same sequence as one draw after another (checked in the tests), at a tenth of it."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self._block: list[float] = []
        self._next = 0

    def _fill(self) -> list[float]:
        return self.rng.standard_normal(NOISE_BLOCK).tolist()

    def draw(self) -> float:
        """The next draw (a method, not ``__call__``: CPython 3.11 specialises a method's
        call, not an instance's)."""
        i = self._next
        if i == len(self._block):
            self._block = self._fill()
            i = 0
        self._next = i + 1
        return self._block[i]


class UniformStream(NormalStream):
    """Uniform draws on [0, 1), in blocks the same way."""

    def _fill(self) -> list[float]:
        return self.rng.random(NOISE_BLOCK).tolist()


@dataclass(frozen=True, slots=True)
class ImuParams:
    period_s: float = 0.010  # 100 Hz
    clock_drift_ppm: float = 0.0  # the IMU's clock against true time
    latency_s: float = 0.019  # from the motion to the frame on the bus
    jitter_s: float = 0.002  # +- uniform, per sample
    drop_fraction: float = 0.005
    angle_noise_deg: float = 0.3
    rate_noise_dps: float = 1.0
    rate_bias_dps: float = 0.3  # standard deviation of the bias at power-up
    bias_walk_dps_per_sqrt_s: float = 0.03
    mounting_offset_deg: float = 3.0  # standard deviation of the mounting offset
    soft_tissue_deg: float = 1.25  # shank only: the wobble's amplitude after a heel strike
    soft_tissue_hz: float = 14.0
    soft_tissue_damping: float = 0.3


@dataclass(frozen=True, slots=True)
class LoadCellParams:
    noise_n: float = 0.3
    offset_n: float = 1.5
    gain_error: float = 0.0  # reading = (1 + gain_error) * force
    lowpass_hz: float = 300.0  # the amplifier's first-order filter
    zero_drift_n_per_min: float = 0.0


@dataclass(slots=True)
class ImuSample:
    """One sample as it leaves the radio: its channels in the sensor frame, and when it
    arrives on the bus (true time, s)."""

    arrival_s: float
    shank: float
    shank_rate: float
    foot: float
    foot_rate: float


NOTHING_ARRIVED: tuple[ImuSample, ...] = ()  # what most SYNCs bring: no new list each time


class SegmentSensor:
    """One IMU's errors on one segment: mounting, noise, the wandering gyro bias."""

    def __init__(self, params: ImuParams, sign: float, rng: np.random.Generator) -> None:
        self.params = params
        self.sign = sign
        self.offset = params.mounting_offset_deg * float(rng.standard_normal())
        self.bias = params.rate_bias_dps * float(rng.standard_normal())
        self.noise = NormalStream(rng)
        self._walk = params.bias_walk_dps_per_sqrt_s * math.sqrt(params.period_s)

    def measure(self, angle: float, rate: float) -> tuple[float, float]:
        p = self.params
        self.bias += self._walk * self.noise.draw()
        pitch = self.sign * angle + self.offset + p.angle_noise_deg * self.noise.draw()
        return pitch, self.sign * rate + self.bias + p.rate_noise_dps * self.noise.draw()


class SoftTissue:
    """The shank sensor's wobble against the bone after each heel strike: ``A e^(-zeta w t)
    sin(w_d t)``, its amplitude varied stride to stride (+-30 %)."""

    def __init__(self, params: ImuParams, rng: np.random.Generator) -> None:
        self.params = params
        self.rng = rng
        w = 2.0 * math.pi * params.soft_tissue_hz
        self.decay = params.soft_tissue_damping * w
        self.w_d = w * math.sqrt(1.0 - params.soft_tissue_damping**2)
        self._strike: float | None = None
        self._amplitude = 0.0

    def heel_strike(self, t: float) -> None:
        self._strike = t
        scale = 1.0 + 0.3 * (2.0 * float(self.rng.random()) - 1.0)
        self._amplitude = self.params.soft_tissue_deg * scale

    def at(self, t: float) -> tuple[float, float]:
        """(angle deg, rate deg/s) of the wobble at ``t``."""
        if self._strike is None or t < self._strike:
            return 0.0, 0.0
        tau = t - self._strike
        if tau * self.decay > 8.0:
            return 0.0, 0.0  # below 0.04 % of its amplitude
        envelope = self._amplitude * math.exp(-self.decay * tau)
        s, c = math.sin(self.w_d * tau), math.cos(self.w_d * tau)
        return envelope * s, envelope * (self.w_d * c - self.decay * s)


class LegImu:
    """A leg's IMU node's sensors: the shank and foot IMUs on one clock and one radio.

    ``record`` takes the true motion every millisecond; ``arrivals(t)`` returns the samples that
    have reached the bus by ``t``, in order."""

    def __init__(self, params: ImuParams, sign: float, rng: np.random.Generator) -> None:
        self.params = params
        self.shank = SegmentSensor(params, sign, np.random.default_rng(rng.integers(1 << 31)))
        self.foot = SegmentSensor(params, sign, np.random.default_rng(rng.integers(1 << 31)))
        self.tissue = SoftTissue(params, np.random.default_rng(rng.integers(1 << 31)))
        self._rng = np.random.default_rng(rng.integers(1 << 31))
        self._uniform = UniformStream(self._rng)  # drops and jitter
        self.period = params.period_s * (1.0 + params.clock_drift_ppm * 1e-6)
        self._next_tick = self.period * float(self._rng.random())  # an arbitrary phase
        self._history: deque[tuple[float, float, float, float, float]] = deque()
        self._in_flight: deque[ImuSample] = deque()
        self.dropped = 0
        self._drift: tuple[float, float] | None = None  # an injected fault: (since, deg/s)

    def start_drift(self, deg_s: float, since: float) -> None:
        """From ``since`` on the shank's angle drifts at ``deg_s`` (its rate does not): a gyro
        bias that the node's attitude filter no longer corrects."""
        self._drift = (since, deg_s)

    def record(self, t: float, shank: float, shank_rate: float, foot: float, foot_rate: float):
        """The segments' true motion at ``t``; samples fall due on the IMU's clock."""
        self._history.append((t, shank, shank_rate, foot, foot_rate))
        while self._next_tick <= t:
            self._sample(self._next_tick)
            self._next_tick += self.period
        horizon = t - HISTORY_S
        history = self._history
        while len(history) > 2 and history[1][0] <= horizon:
            history.popleft()

    def _sample(self, tick: float) -> None:
        p = self.params
        if self._uniform.draw() < p.drop_fraction:  # a lost radio packet
            self.dropped += 1
            return
        jitter = p.jitter_s * (2.0 * self._uniform.draw() - 1.0)
        _, shank, shank_rate, foot, foot_rate = self._motion_at(tick)
        wobble, wobble_rate = self.tissue.at(tick)
        if self._drift is not None and tick > self._drift[0]:
            wobble += self._drift[1] * (tick - self._drift[0])
        pitch_s, rate_s = self.shank.measure(shank + wobble, shank_rate + wobble_rate)
        pitch_f, rate_f = self.foot.measure(foot, foot_rate)
        arrival = max(tick + p.latency_s + jitter, tick)
        if self._in_flight and arrival < self._in_flight[-1].arrival_s:
            arrival = self._in_flight[-1].arrival_s  # one radio: packets arrive in order
        self._in_flight.append(ImuSample(arrival, pitch_s, rate_s, pitch_f, rate_f))

    def _motion_at(self, t: float) -> tuple[float, float, float, float, float]:
        """The newest recorded motion no later than ``t`` (the oldest if none is)."""
        history = self._history
        for entry in reversed(history):
            if entry[0] <= t:
                return entry
        return history[0]

    def arrivals(self, t: float) -> Sequence[ImuSample]:
        """The samples on the bus by ``t``, oldest first."""
        flight = self._in_flight
        if not flight or flight[0].arrival_s > t:
            return NOTHING_ARRIVED  # nine SYNCs in ten
        out = []
        while flight and flight[0].arrival_s <= t:
            out.append(flight.popleft())
        return out


class LoadCell:
    def __init__(self, params: LoadCellParams, rng: np.random.Generator, dt: float) -> None:
        self.params = params
        self.noise = NormalStream(rng)
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * params.lowpass_hz * dt)
        self.gain = 1.0 + params.gain_error
        self.drift_per_step = params.zero_drift_n_per_min / 60.0 * dt
        self.filtered = 0.0
        self.zero = params.offset_n

    def read(self, force_n: float) -> float:
        """One 1 kHz sample of the amplifier's output, N."""
        self.filtered += self.alpha * (self.gain * force_n - self.filtered)
        self.zero += self.drift_per_step
        return self.filtered + self.zero + self.params.noise_n * self.noise.draw()

"""The sensors as the hardware delivers them: IMUs over a wireless link, heel load cells.

* **IMU** (Xsens Awinda class): sagittal pitch and pitch rate at 100 Hz, in the sensor's frame
  (mounting sign and a mounting offset, which the controller's standing calibration removes),
  with white noise on both, a constant gyroscope bias, and the latency of the wireless link
  (a sample reaches the bus ``latency_s`` after the motion it shows).
* **Load cell** (Futek LSB205 with its amplifier): the cable tension at the heel with white
  noise and a zero offset, sampled at 1 kHz.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

NOISE_BLOCK = 1024
HISTORY_TRIM = 64  # motion samples kept before the ones older than the latency are dropped


class NormalStream:
    """Standard normal draws, taken from the generator in blocks. A scalar draw from numpy's
    ``Generator`` costs ~0.8 us, and the sensors draw six per millisecond; a block gives the
    very same sequence as one draw after another (checked in the tests), at a tenth of it."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self._block: list[float] = []
        self._next = 0

    def __call__(self) -> float:
        i = self._next
        if i == len(self._block):
            self._block = self.rng.standard_normal(NOISE_BLOCK).tolist()
            i = 0
        self._next = i + 1
        return self._block[i]


@dataclass(frozen=True, slots=True)
class ImuParams:
    angle_noise_deg: float = 0.15
    rate_noise_dps: float = 1.0
    rate_bias_dps: float = 0.3
    mounting_offset_deg: float = 3.0  # standard deviation of the mounting offset
    latency_s: float = 0.010


@dataclass(frozen=True, slots=True)
class LoadCellParams:
    noise_n: float = 0.3
    offset_n: float = 1.5


class ImuSensor:
    """One IMU on one segment."""

    def __init__(self, params: ImuParams, sign: float, rng: np.random.Generator) -> None:
        self.params = params
        self.sign = sign
        self.rng = rng
        self.offset = params.mounting_offset_deg * float(rng.standard_normal())
        self.bias = params.rate_bias_dps * float(rng.choice((-1.0, 1.0)))
        self.noise = NormalStream(rng)
        self._history: deque[tuple[float, float, float]] = deque()

    def record(self, t: float, angle: float, rate: float) -> None:
        """The segment's true motion at ``t`` (called every millisecond)."""
        history = self._history
        history.append((t, angle, rate))
        if len(history) > HISTORY_TRIM:  # now and then, not every millisecond
            horizon = t - self.params.latency_s - 0.01
            while len(history) > 2 and history[1][0] <= horizon:
                history.popleft()

    def read(self, t: float) -> tuple[float, float]:
        """(pitch, rate) in the sensor frame as it arrives at ``t``: the motion of
        ``t - latency``, with noise."""
        target = t - self.params.latency_s
        sample = self._history[0]  # older than anything kept: the oldest
        for entry in reversed(self._history):  # the newest motion no later than the target
            if entry[0] <= target:
                sample = entry
                break
        _, angle, rate = sample
        p = self.params
        pitch = self.sign * angle + self.offset + p.angle_noise_deg * self.noise()
        rate = self.sign * rate + self.bias + p.rate_noise_dps * self.noise()
        return pitch, rate


class LoadCell:
    def __init__(self, params: LoadCellParams, rng: np.random.Generator) -> None:
        self.params = params
        self.noise = NormalStream(rng)

    def read(self, force_n: float) -> float:
        return force_n + self.params.offset_n + self.params.noise_n * self.noise()

"""The emulated person's gait: Fourier series over gait phase, interpolated in speed and slope.

The coefficients in ``gait_model.json`` are fitted by ``tools/fit_gait_model.py`` to public mean
curves (Koelewijn 2019, van der Zee 2022, Hamner 2013; the file lists them). Per condition
they give, over the phase of the gait cycle (0 = heel strike), the shank angle, the foot pitch
(both deg, the paper's conventions) and the biological ankle plantarflexion moment (N m/kg),
with the stride time and the foot-off phase.

* **Speed**: coefficients, stride time and foot-off phase are interpolated linearly between the
  two recorded speeds around the requested one (level walking 0.7-2.0 m/s, running 2-3 m/s),
  and held at the ends outside that range.
* **Slope**: the data's ramps are 8 % grades (4.57 deg) at 1.3 m/s. A ramp of ``s`` degrees
  adds ``s / 4.57`` times the difference between the 8 % condition and the level one of the same
  study to the level-walking shape at the requested speed: a linear extrapolation in slope, by
  2.19 for the paper's 10 deg ramps. Joint kinematics of slope walking change close to linearly
  with grade over this range (e.g. McIntosh et al. 2006, J Biomech 39: 2491), which is what
  makes the extrapolation reasonable; it is still an extrapolation.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass
from functools import cache, cached_property
from pathlib import Path

import numpy as np

SIGNALS = ("shank_angle", "foot_pitch", "ankle_moment")
TABLE_NODES = 512  # Hermite nodes per cycle: < 1.2e-6 deg and 0.002 deg/s from the series
MODEL_PATH = Path(__file__).with_name("gait_model.json")
RAMP_GRADE_DEG = math.degrees(math.atan(0.08))
ACTIVITIES = ("LW", "LR", "RA", "RD")
DEFAULT_SLOPE_DEG = {"LW": 0.0, "LR": 0.0, "RA": 10.0, "RD": -10.0}


def fourier_basis(phase: np.ndarray, harmonics: int) -> np.ndarray:
    """Columns 1, cos(2 pi k phase), sin(2 pi k phase) for k = 1..harmonics."""
    x = 2.0 * np.pi * np.asarray(phase)[:, None] * np.arange(1, harmonics + 1)
    out = np.empty((len(x), 2 * harmonics + 1))
    out[:, 0] = 1.0
    out[:, 1::2] = np.cos(x)
    out[:, 2::2] = np.sin(x)
    return out


@dataclass(frozen=True)
class GaitShape:
    """One gait condition: what the leg does over one cycle."""

    activity: str
    speed: float
    slope_deg: float
    stride_time: float
    foot_off_phase: float
    coefficients: np.ndarray  # (3 signals, 2K+1)

    @property
    def harmonics(self) -> int:
        return (self.coefficients.shape[1] - 1) // 2

    def evaluate(self, phase: float) -> tuple[np.ndarray, np.ndarray]:
        """(values, d/dphase) of shank angle, foot pitch and moment at one phase (the series
        itself; the 1 kHz loop reads ``table``)."""
        at = np.array([phase])
        return self.sample(at)[:, 0], self.sample_slopes(at)[:, 0]

    def sample(self, phase: np.ndarray) -> np.ndarray:
        """Values of the three signals at many phases: (3, n)."""
        return self.coefficients @ fourier_basis(phase, self.harmonics).T

    def sample_slopes(self, phase: np.ndarray) -> np.ndarray:
        """d/dphase of the three signals at many phases: (3, n)."""
        k = np.arange(1, self.harmonics + 1)
        x = 2.0 * np.pi * np.asarray(phase)[:, None] * k
        a, b = self.coefficients[:, 1::2], self.coefficients[:, 2::2]
        return 2.0 * np.pi * ((b * k) @ np.cos(x).T - (a * k) @ np.sin(x).T)

    @cached_property
    def table(self) -> GaitTable:
        """The cycle tabulated for the 1 kHz loop (built once per shape)."""
        return GaitTable.of(self)


class GaitTable:
    """One gait cycle for the 1 kHz loop: the series' values and phase slopes at
    ``TABLE_NODES`` phases, between them a cubic Hermite spline, exact at the nodes.

    Evaluating 12 harmonics of three signals with numpy took ~45 us a call, twice a
    millisecond; a spline through values and slopes is a few multiplications per signal, and
    at 512 nodes it stays within 1.2e-6 deg and 0.002 deg/s of the series on every condition
    of the model (``tests/test_plant.py``), far under the IMUs' 0.01 deg resolution.
    """

    def __init__(self, values: np.ndarray, slopes: np.ndarray) -> None:
        n = values.shape[1] - 1  # the last node repeats the first (periodic)
        self.nodes = n
        self.step = 1.0 / n
        self.shank, self.foot, self.moment = (v.tolist() for v in values)
        self.shank_slope, self.foot_slope, self.moment_slope = (
            s.tolist() for s in slopes * self.step
        )

    @classmethod
    def of(cls, shape: GaitShape, nodes: int = TABLE_NODES) -> GaitTable:
        phases = np.arange(nodes + 1) / nodes
        return cls(shape.sample(phases), shape.sample_slopes(phases))

    def evaluate(self, phase: float) -> tuple[float, float, float, float, float]:
        """(shank, d shank/d phase, foot, d foot/d phase, moment) at ``phase`` in [0, 1)."""
        x = phase * self.nodes
        i = int(x)
        if i >= self.nodes:  # a phase just below 1 can round to x == nodes: the last node
            i = self.nodes - 1
        u = x - i
        u2 = u * u
        u3 = u2 * u
        # Hermite basis on [node i, node i + 1]; the slopes are stored times the node step
        h00 = 2.0 * u3 - 3.0 * u2 + 1.0
        h01 = 1.0 - h00
        h10 = u3 - 2.0 * u2 + u
        h11 = u3 - u2
        g0 = 6.0 * (u2 - u)  # d h00 / du; d h01 / du = -g0
        g10 = 3.0 * u2 - 4.0 * u + 1.0
        g11 = 3.0 * u2 - 2.0 * u
        j = i + 1
        sv, ss, fv, fs = self.shank, self.shank_slope, self.foot, self.foot_slope
        mv, ms = self.moment, self.moment_slope
        n = self.nodes
        return (
            h00 * sv[i] + h01 * sv[j] + h10 * ss[i] + h11 * ss[j],
            (g0 * (sv[i] - sv[j]) + g10 * ss[i] + g11 * ss[j]) * n,
            h00 * fv[i] + h01 * fv[j] + h10 * fs[i] + h11 * fs[j],
            (g0 * (fv[i] - fv[j]) + g10 * fs[i] + g11 * fs[j]) * n,
            h00 * mv[i] + h01 * mv[j] + h10 * ms[i] + h11 * ms[j],
        )


@cache
def _data() -> dict:
    return json.loads(MODEL_PATH.read_text())


def _as_shape(entry: dict, activity: str) -> GaitShape:
    return GaitShape(
        activity,
        entry["speed"],
        entry["slope_deg"],
        entry["stride_time"],
        entry["foot_off_phase"],
        np.array([entry[s] for s in SIGNALS]),
    )


def _blend(
    a: GaitShape, b: GaitShape, w: float, activity: str, speed: float, slope: float
) -> GaitShape:
    return GaitShape(
        activity,
        speed,
        slope,
        (1 - w) * a.stride_time + w * b.stride_time,
        (1 - w) * a.foot_off_phase + w * b.foot_off_phase,
        (1 - w) * a.coefficients + w * b.coefficients,
    )


def _interpolate(entries: list[dict], activity: str, speed: float) -> GaitShape:
    shapes = sorted((_as_shape(e, activity) for e in entries), key=lambda s: s.speed)
    if speed <= shapes[0].speed:
        return _blend(shapes[0], shapes[0], 0.0, activity, speed, 0.0)
    for lo, hi in itertools.pairwise(shapes):
        if speed <= hi.speed:
            return _blend(lo, hi, (speed - lo.speed) / (hi.speed - lo.speed), activity, speed, 0.0)
    return _blend(shapes[-1], shapes[-1], 0.0, activity, speed, 0.0)


def speed_range(activity: str) -> tuple[float, float]:
    entries = _data()["LR" if activity == "LR" else "LW"]
    speeds = [e["speed"] for e in entries]
    return min(speeds), max(speeds)


def gait_shape(activity: str, speed: float, slope_deg: float | None = None) -> GaitShape:
    """The gait of ``activity`` at ``speed`` m/s on a ``slope_deg`` incline."""
    if activity not in ACTIVITIES:
        raise ValueError(f"activity must be one of {', '.join(ACTIVITIES)}, got {activity!r}")
    if not speed > 0:
        raise ValueError(f"speed must be positive, got {speed}")
    slope = DEFAULT_SLOPE_DEG[activity] if slope_deg is None else slope_deg
    data = _data()
    if activity == "LR":
        return _interpolate(data["LR"], "LR", speed)
    base = _interpolate(data["LW"], activity, speed)
    if slope == 0.0:
        return base
    ref = data["ramp_reference"]
    level = _as_shape(ref["LW"], "LW")
    ramp = _as_shape(ref["RA" if slope > 0 else "RD"], activity)
    scale = abs(slope) / RAMP_GRADE_DEG
    return GaitShape(
        activity,
        speed,
        slope,
        base.stride_time + scale * (ramp.stride_time - level.stride_time),
        base.foot_off_phase + scale * (ramp.foot_off_phase - level.foot_off_phase),
        base.coefficients + scale * (ramp.coefficients - level.coefficients),
    )

"""The time-based baseline of session 2: its curve against its source's parameters, and the
loss of step that makes it the paper's foil."""

from __future__ import annotations

import numpy as np
import pytest

from jobs.experiments.time_based import (
    BRYAN_2022,
    TIMINGS,
    ZHANG_2017,
    DetectedStride,
    TimeBasedTiming,
    time_based_curve,
    time_based_force,
)
from jobs.metrics import _pearson

FRACTIONS = np.linspace(0.0, 1.0, 10_001)


def _curve(timing: TimeBasedTiming) -> np.ndarray:
    return np.array([time_based_force(p, timing, peak_force=200.0) for p in FRACTIONS])


def test_zhang_curve_has_the_papers_peak_time_rise_time_and_fall_time():
    """Zhang et al. give the curve as peak time 52.9 %, rise time 26.2 % and fall time 9.8 %
    of the stride: read them back off the curve itself."""
    curve = _curve(ZHANG_2017)
    on = FRACTIONS[curve > 0.0]
    peak = FRACTIONS[np.argmax(curve)]
    assert curve.max() == pytest.approx(200.0, rel=1e-6)
    assert peak == pytest.approx(0.529, abs=2e-4)
    assert peak - on[0] == pytest.approx(0.262, abs=2e-4)
    assert on[-1] - peak == pytest.approx(0.098, abs=2e-4)


def test_curve_rises_and_falls_smoothly_with_flat_nodes():
    """One hump: monotone up to the peak and down after it, no step at any node (zero slope
    at onset, peak and offset, as the source's spline has)."""
    for timing in (ZHANG_2017, BRYAN_2022):
        curve = _curve(timing)
        k = int(np.argmax(curve))
        assert np.all(np.diff(curve[: k + 1]) >= -1e-9)
        assert np.all(np.diff(curve[k:]) <= 1e-9)
        step = np.abs(np.diff(curve)).max()
        assert step < 200.0 * 3.0 * (FRACTIONS[1] / (timing.offset - timing.peak))


def test_bad_timing_is_refused():
    with pytest.raises(ValueError, match="onset < peak < offset"):
        TimeBasedTiming(0.5, 0.4, 0.6, "stride", "bad")
    with pytest.raises(ValueError):
        TimeBasedTiming(0.2, 0.5, 1.2, "stride", "bad")


def test_rd_has_no_time_based_profile_as_in_the_paper():
    assert set(TIMINGS) == {"LW", "LR", "RA"}


def _walk(durations: list[float], stance_fraction: float = 0.62) -> list[DetectedStride]:
    contacts = np.concatenate([[0.0], np.cumsum(durations)])
    return [
        DetectedStride(float(c), float(c + stance_fraction * d))
        for c, d in zip(contacts[:-1], durations, strict=True)
    ] + [DetectedStride(float(contacts[-1]), None)]


def test_a_stride_is_timed_by_the_mean_of_the_ones_before_it():
    """Three 1.0 s strides then a 1.3 s one: the long stride's profile ends 0.627 s after its
    contact, as the shorter ones did, not 0.627 of its own duration."""
    strides = _walk([1.0, 1.0, 1.0, 1.3, 1.0])
    t = np.arange(0.0, 5.3, 0.001)
    curve = time_based_curve(t, strides, ZHANG_2017)
    assert not curve[t < 3.0].any()  # no history of three strides before the fourth
    long_stride = (t >= 3.0) & (t < 4.3)
    on = t[long_stride][curve[long_stride] > 0]
    assert on[0] - 3.0 == pytest.approx(0.267, abs=0.002)
    assert on[-1] - 3.0 == pytest.approx(0.627, abs=0.002)


def test_stance_timing_uses_the_previous_stances():
    strides = _walk([0.7] * 5, stance_fraction=0.4)  # stances of 0.28 s
    t = np.arange(0.0, 3.5, 0.001)
    curve = time_based_curve(t, strides, BRYAN_2022)
    stride = (t >= 2.1) & (t < 2.8)
    peak = t[stride][np.argmax(curve[stride])] - 2.1
    assert peak == pytest.approx(0.8 * 0.28, abs=0.002)
    assert not curve[stride][t[stride] - 2.1 > 0.281].any()  # off at the expected toe-off


def test_time_based_loses_step_when_a_stride_is_not_as_long_as_the_last_ones():
    """The failure mode the paper shows it for: a moment that follows the phase of a stride
    longer or shorter than the ones before it. The time-based profile keeps the old timing,
    so its r with that moment falls, while it stays high for a stride of the usual length."""

    def moment(t: np.ndarray, contact: float, duration: float) -> np.ndarray:
        """Rises from 10 % of its own stride to a peak at 50 %, gone at 62 % (half-cosines)."""
        phase = (t - contact) / duration
        rise = 0.5 - 0.5 * np.cos(np.pi * (phase - 0.1) / 0.4)
        fall = 0.5 + 0.5 * np.cos(np.pi * (phase - 0.5) / 0.12)
        return np.where(
            phase < 0.1, 0.0, np.where(phase < 0.5, rise, np.where(phase < 0.62, fall, 0.0))
        )

    t = np.arange(0.0, 6.0, 0.001)

    def r_of_fifth_stride(stretch: float) -> float:
        curve = time_based_curve(t, _walk([1.0, 1.0, 1.0, 1.0, stretch, 1.0]), ZHANG_2017)
        stance = (t >= 4.0) & (t < 4.0 + 0.62 * stretch)
        return _pearson(curve[stance], moment(t[stance], 4.0, stretch))

    usual = r_of_fifth_stride(1.0)
    assert usual > 0.75
    for stretch in (1.35, 0.8):  # backward- and forward-like: longer and shorter
        assert r_of_fifth_stride(stretch) < usual - 0.2

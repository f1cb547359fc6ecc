"""The time-based baseline of session 2: the kind of profile the paper compares with (Fig. 7).

A time-based exosuit controller does not measure where in the gait cycle the wearer is: it
counts time from the last heel strike it detected and divides by the mean duration of the
previous strides (or stances). Its force is a four-parameter curve over that percent: onset,
peak time, offset and peak force. Between the three nodes the curve is a cubic with zero slope
at each node (force 0 at onset, the peak force at the peak time, 0 at offset), the shape of the
spline of Zhang et al. (2017). The peak force scales the curve and leaves Pearson's r alone.

The paper's own sources for these profiles (its refs. 46-48, one per activity) are not in the
text available to this project; the timings below are published ones we could cite, each with
what it says and what we had to add:

* **LW**, Zhang et al., "Human-in-the-loop optimization of exoskeleton assistance during
  walking", Science 356:1280-1284 (2017), doi:10.1126/science.aal5054: the means of the
  optimised parameters over participants, peak time 52.9 % of stride, rise time 26.2 % and
  fall time 9.8 % (onset 26.7 %, offset 62.7 % of the stride, from heel strike). These
  figures are as we know the paper's text; no copy of it was at hand to check them against,
  so check them before citing a result.
* **LR**, Bryan et al., "Characterizing the relationship between peak assistance torque and
  metabolic cost reduction during running with ankle exoskeletons", J NeuroEng Rehabil
  (2022), doi:10.1186/s12984-022-01023-5: optimised peak at 80 % of stance and removal at
  toe-off (100 % of stance), across participants and torque levels (read in its published
  abstract). The onset is not in the abstract: the rise starts at foot strike (0 % of
  stance) here. Timed over the mean duration of the previous stances, as a stance-based
  running controller does.
* **RA**: no published ramp-ascent timing could be read here; a time-based controller without
  a ramp tuning of its own runs its walking timing on the ramp, so RA uses LW's (Zhang 2017).
* **RD**: none, as in the paper ("we did not find a time-based profile generation method
  designed for assisting human ramp descending").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

#: strides (or stances) whose mean duration times the next one, as time-based controllers do
HISTORY_STRIDES = 3


@dataclass(frozen=True)
class TimeBasedTiming:
    """Onset, peak and offset as fractions of ``basis``, counted from heel strike."""

    onset: float
    peak: float
    offset: float
    basis: Literal["stride", "stance"]
    source: str

    def __post_init__(self) -> None:
        if not 0.0 <= self.onset < self.peak < self.offset <= 1.0:
            raise ValueError(
                f"time-based timing needs 0 <= onset < peak < offset <= 1, got "
                f"{self.onset}, {self.peak}, {self.offset}"
            )


ZHANG_2017 = TimeBasedTiming(
    onset=0.529 - 0.262,
    peak=0.529,
    offset=0.529 + 0.098,
    basis="stride",
    source="Zhang et al. 2017, Science 356:1280 (optimised means, % of stride)",
)
BRYAN_2022 = TimeBasedTiming(
    onset=0.0,
    peak=0.80,
    offset=1.0,
    basis="stance",
    source="Bryan et al. 2022, J NeuroEng Rehabil, doi:10.1186/s12984-022-01023-5 (peak 80 %, "
    "off 100 % of stance; onset at foot strike assumed)",
)
#: per activity; RD has none (as in the paper)
TIMINGS: dict[str, TimeBasedTiming] = {"LW": ZHANG_2017, "LR": BRYAN_2022, "RA": ZHANG_2017}


def time_based_force(fraction: float, timing: TimeBasedTiming, peak_force: float = 1.0) -> float:
    """The four-parameter curve at ``fraction`` of the basis (stride or stance)."""
    if fraction <= timing.onset or fraction >= timing.offset:
        return 0.0
    if fraction <= timing.peak:
        u = (fraction - timing.onset) / (timing.peak - timing.onset)
        return peak_force * u * u * (3.0 - 2.0 * u)
    v = (fraction - timing.peak) / (timing.offset - timing.peak)
    return peak_force * (1.0 - v * v * (3.0 - 2.0 * v))


@dataclass(frozen=True)
class DetectedStride:
    """What a time-based controller knows of one stride: its own event times."""

    t_foot_contact: float
    t_foot_off: float | None


def time_based_curve(
    t: np.ndarray,
    strides: Sequence[DetectedStride],
    timing: TimeBasedTiming,
    history: int = HISTORY_STRIDES,
) -> np.ndarray:
    """The time-based profile over the times ``t``, from the controller's detected strides
    alone. Within a stride the fraction is the time since its contact over the mean duration
    of the ``history`` strides (or stances) before it; none before the first full history."""
    contacts = [s.t_foot_contact for s in strides]
    out = np.zeros(len(t))
    for k in range(history, len(strides)):
        period = _mean_period(strides, k, timing.basis, history)
        if period is None:
            continue
        start = contacts[k]
        end = contacts[k + 1] if k + 1 < len(contacts) else np.inf
        window = (t >= start) & (t < end)
        out[window] = [time_based_force((ti - start) / period, timing) for ti in t[window]]
    return out


def _mean_period(
    strides: Sequence[DetectedStride], k: int, basis: str, history: int
) -> float | None:
    previous = range(k - history, k)
    if basis == "stride":
        durations = [strides[j + 1].t_foot_contact - strides[j].t_foot_contact for j in previous]
    else:
        offs = [strides[j].t_foot_off for j in previous]
        if any(fo is None for fo in offs):
            return None
        durations = [fo - strides[j].t_foot_contact for fo, j in zip(offs, previous, strict=True)]
    mean = sum(durations) / len(durations)
    return mean if mean > 0.0 else None

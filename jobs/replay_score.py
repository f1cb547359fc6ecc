"""How well the firmware's gait processing reads real gait: events, the peak, the profile.

Issue 14's score, on every recording of ``../shared/gait`` (``tools/score_replay.py`` prints
it). A recording is a condition's measured mean cycle (``hil.gait_data``: the predsim walking
curves, and the mean of each Hamner 2013 running trial's strides) repeated stride after stride
as an IMU would sample it (100 Hz, 0.3 deg and 2 deg/s of noise, 2 % stride-time jitter), with
the force plate's events carried along: heel strike at the cycle's start, toe-off where its
vertical force falls under 5 % of body weight. The mean cycles are what ``../shared/gait``
holds; the running trials' own two or three strides are too few for a score from the 12th
stride on, so their mean cycle is repeated too.

The replay is ``firmware_py.replay.replay``, the code behind ``exo replay --samples``: the
firmware's ``GaitTracker`` sample by sample. Per recording, the first two strides skipped:

* **events**: median |detected - true| of the foot contact (maximum foot pitch) against the
  heel strike and of the foot-off (minimum foot pitch rate) against the toe-off, in % of that
  stride's true period;
* **peak**: median |theta_mdf - the shank angle at the true peak plantarflexion moment|, deg;
* **profile**: per stride from the 12th on, Pearson r between ``f_des_normalized`` and the
  true ankle moment over the true stance; the median over strides;
* **missed** and **extra** events: true events with no detection within a third of a stride,
  detections with no true event.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass, field

import numpy as np

from firmware_py.params import ControllerParams
from firmware_py.replay import ImuRecording, replay
from hil.gait_data import GaitCycle, SampledWalk, hamner_cycle, predsim_cycles, sample_walk

STRIDES = 24
SKIPPED_STRIDES = 2
PROFILE_FROM_STRIDE = 12  # 1-based, as the issue counts: the profile has converged by then
NOISE = {"angle_noise_deg": 0.3, "rate_noise_dps": 2.0, "stride_jitter": 0.02}
HAMNER_TRIALS = (("subject01", "run200"), ("subject01", "run300"), ("subject02", "run200"))


@dataclass
class Score:
    recording: str
    activity: str
    method: str
    contact_gc: float  # median |error|, % of the stride
    foot_off_gc: float
    peak_deg: float
    profile_r: float
    missed: int
    extra: int
    details: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "details"}


def recordings() -> list[GaitCycle]:
    """Every condition of ``../shared/gait``: seven walking, three running."""
    return [*predsim_cycles(), *(hamner_cycle(s, t) for s, t in HAMNER_TRIALS)]


def walk_of(cycle: GaitCycle, seed: int = 0) -> SampledWalk:
    return sample_walk(cycle, STRIDES, seed=seed, **NOISE)


def score(
    cycle: GaitCycle, params: ControllerParams | None = None, method: str = "paper", seed: int = 0
) -> Score:
    """One recording's score (see the module's docstring)."""
    walk = walk_of(cycle, seed)
    rec = ImuRecording(
        walk.time, walk.shank_angle, walk.foot_pitch, walk.shank_rate, walk.foot_rate
    )
    result = replay(rec, params, with_samples=True)
    strikes, offs = walk.heel_strikes, walk.foot_offs
    scored_from = strikes[SKIPPED_STRIDES]
    contacts = np.array([s.t_foot_contact for s in result.strides])
    foot_offs = np.array([s.t_foot_off for s in result.strides])
    fc_err, fc_missed, fc_extra = _event_errors(contacts, strikes, strikes, scored_from)
    fo_err, fo_missed, fo_extra = _event_errors(foot_offs, offs, strikes, scored_from)
    peaks = [
        abs(s.theta_mdf - walk.peak_moment_shank[k])
        for s in result.strides
        if s.t_foot_contact >= scored_from
        and (k := _stride_of(s.t_foot_contact, strikes)) is not None
    ]
    r = _profile_r(result.samples, walk)
    return Score(
        recording=cycle.source,
        activity=cycle.activity,
        method=method,
        contact_gc=_median(fc_err),
        foot_off_gc=_median(fo_err),
        peak_deg=_median(peaks),
        profile_r=_median(r),
        missed=fc_missed + fo_missed,
        extra=fc_extra + fo_extra,
        details={"contact_errors_gc": fc_err, "foot_off_errors_gc": fo_err, "r": r},
    )


def _median(values: list[float]) -> float:
    return statistics.median(values) if values else float("nan")


def _stride_of(t: float, strikes: np.ndarray) -> int | None:
    """The index of the true stride (heel strike to heel strike) that ``t`` falls in, within a
    third of a stride before its heel strike (an early contact belongs to the stride it
    opens)."""
    k = int(np.searchsorted(strikes, t, side="right")) - 1
    if k + 1 < len(strikes) and strikes[k + 1] - t < (strikes[k + 1] - strikes[k]) / 3:
        k += 1  # just before the next heel strike: that stride's contact
    return k if 0 <= k < len(strikes) - 1 else None


def _event_errors(
    detected: np.ndarray, truth: np.ndarray, strikes: np.ndarray, scored_from: float
) -> tuple[list[float], int, int]:
    """|detected - true| in % of the true stride, one to one within a third of a stride; the
    true events and detections before ``scored_from`` (less a third of a stride) left out."""
    period = float(np.median(np.diff(strikes)))
    window = period / 3.0
    start = scored_from - window
    truth = truth[(truth >= start) & (truth <= strikes[-1] - window)]
    detected = detected[(detected >= start) & (detected <= strikes[-1] - window)]
    used: set[int] = set()
    errors = []
    for t in truth:
        if len(detected) == 0:
            break
        i = int(np.argmin(np.abs(detected - t)))
        if abs(detected[i] - t) < window and i not in used:
            used.add(i)
            k = int(np.clip(np.searchsorted(strikes, t, side="right") - 1, 0, len(strikes) - 2))
            errors.append(100.0 * abs(detected[i] - t) / (strikes[k + 1] - strikes[k]))
    return errors, len(truth) - len(used), len(detected) - len(used)


def _profile_r(samples: list[dict], walk: SampledWalk) -> list[float]:
    """Pearson r over each true stance from the PROFILE_FROM_STRIDE-th stride on."""
    t = np.array([s["t"] for s in samples])
    f = np.array([s["f_des_normalized"] for s in samples])
    moment = np.interp(t, walk.time, walk.ankle_moment)
    out = []
    for k in range(PROFILE_FROM_STRIDE - 1, len(walk.foot_offs)):
        stance = (t >= walk.heel_strikes[k]) & (t < walk.foot_offs[k])
        if np.count_nonzero(stance) < 3:
            continue
        a, b = f[stance], moment[stance]
        if np.std(a) == 0.0 or np.std(b) == 0.0:
            out.append(0.0)  # no profile at all over a stance: no correlation
            continue
        out.append(float(np.corrcoef(a, b)[0, 1]))
    return out


def score_all(params: ControllerParams | None = None, method: str = "paper") -> list[Score]:
    return [score(cycle, params, method) for cycle in recordings()]


def format_table(scores: list[Score]) -> str:
    lines = [
        "| recording | activity | method | contact %GC | foot-off %GC | peak deg | r | "
        "missed | extra |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for s in scores:
        lines.append(
            f"| {s.recording} | {s.activity} | {s.method} | {s.contact_gc:.2f} | "
            f"{s.foot_off_gc:.2f} | {s.peak_deg:.2f} | {s.profile_r:.3f} | {s.missed} | "
            f"{s.extra} |"
        )
    return "\n".join(lines)

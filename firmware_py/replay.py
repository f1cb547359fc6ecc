"""Offline replay: run the firmware's IMU processing on a recorded IMU file.

For researchers with their own recordings: the CSV holds ``t`` (s), ``shank_angle`` and
``foot_angle`` (deg, the paper's conventions: shank positive with the ankle behind the knee, foot
pitch positive forefoot-up, both zero standing), and optionally ``shank_rate`` and ``foot_rate``
(deg/s; differentiated when absent). Whatever its sample rate, the file is resampled to the
firmware's IMU rate (100 Hz) and fed sample by sample to the same ``GaitTracker`` the controller
runs, so the strides, events and profile parameters are exactly what the exoskeleton would have
used.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from firmware_py.core.angles import LegKinematics
from firmware_py.core.gait_tracker import GaitTracker, StrideRecord
from firmware_py.params import GRAVITY, ControllerParams

REQUIRED_COLUMNS = ("t", "shank_angle", "foot_angle")
OPTIONAL_COLUMNS = ("shank_rate", "foot_rate")


class ReplayInputError(ValueError):
    """An IMU file that cannot be replayed; the message says where and why."""


@dataclass(frozen=True)
class ImuRecording:
    t: np.ndarray
    shank_angle: np.ndarray
    foot_angle: np.ndarray
    shank_rate: np.ndarray | None = None
    foot_rate: np.ndarray | None = None


@dataclass
class ReplayResult:
    strides: list[StrideRecord]
    samples: list[dict] = field(default_factory=list)
    sample_rate_hz: float = 100.0
    duration_s: float = 0.0


def read_imu_csv(path: str | Path) -> ImuRecording:
    """Read and validate an IMU CSV file; raises ``ReplayInputError`` naming the problem."""
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except FileNotFoundError:
        raise ReplayInputError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ReplayInputError(f"{path}: cannot be read: {exc}") from None
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if not rows:
        raise ReplayInputError(f"{path}: the file is empty")
    header = [c.strip() for c in rows[0]]
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise ReplayInputError(
            f"{path}: missing column(s) {', '.join(missing)} (header: {', '.join(header)})"
        )
    wanted = [c for c in (*REQUIRED_COLUMNS, *OPTIONAL_COLUMNS) if c in header]
    index = {c: header.index(c) for c in wanted}
    values: dict[str, list[float]] = {c: [] for c in wanted}
    for line_no, row in enumerate(rows[1:], start=2):
        for c in wanted:
            values[c].append(_cell(path, line_no, row, index[c], c))
    if len(values["t"]) < 2:
        raise ReplayInputError(f"{path}: needs at least two samples, has {len(values['t'])}")
    t = np.asarray(values["t"])
    bad = np.flatnonzero(np.diff(t) <= 0)
    if len(bad):
        i = int(bad[0])
        raise ReplayInputError(
            f"{path} line {i + 3}: time {t[i + 1]} does not increase (previous {t[i]})"
        )
    arrays = {c: np.asarray(v) for c, v in values.items()}
    return ImuRecording(
        t=arrays["t"],
        shank_angle=arrays["shank_angle"],
        foot_angle=arrays["foot_angle"],
        shank_rate=arrays.get("shank_rate"),
        foot_rate=arrays.get("foot_rate"),
    )


def _cell(path: Path, line_no: int, row: list[str], i: int, column: str) -> float:
    if i >= len(row) or not row[i].strip():
        raise ReplayInputError(f"{path} line {line_no}: no value in column '{column}'")
    try:
        value = float(row[i])
    except ValueError:
        raise ReplayInputError(
            f"{path} line {line_no}: column '{column}': {row[i].strip()!r} is not a number"
        ) from None
    if not math.isfinite(value):
        raise ReplayInputError(f"{path} line {line_no}: column '{column}' is {row[i].strip()}")
    return value


def replay(
    rec: ImuRecording,
    params: ControllerParams | None = None,
    with_samples: bool = False,
    body_mass_kg: float | None = None,
) -> ReplayResult:
    """Feed a recording, resampled to the IMU rate, through the firmware's gait tracker."""
    params = params or ControllerParams()
    rate = params.imu_rate_hz
    grid = rec.t[0] + np.arange(math.floor((rec.t[-1] - rec.t[0]) * rate) + 1) / rate
    shank = np.interp(grid, rec.t, rec.shank_angle)
    foot = np.interp(grid, rec.t, rec.foot_angle)
    shank_rate = (
        np.interp(grid, rec.t, rec.shank_rate)
        if rec.shank_rate is not None
        else smooth_derivative(shank, 1.0 / rate)
    )
    foot_rate = (
        np.interp(grid, rec.t, rec.foot_rate)
        if rec.foot_rate is not None
        else smooth_derivative(foot, 1.0 / rate)
    )
    columns = (shank, shank_rate, foot, foot_rate)
    tracker = GaitTracker(params.profile, params.events, params.estimator)
    amplitude = (
        params.profile.assist_fraction * body_mass_kg * GRAVITY
        if body_mass_kg is not None
        else None
    )
    samples = []
    for t, shank, shank_dot, foot, foot_dot in zip(grid, *columns, strict=True):
        tracker.step(
            LegKinematics(float(t), float(shank), float(shank_dot), float(foot), float(foot_dot))
        )
        if with_samples:
            samples.append(_sample(tracker, float(t), float(shank), amplitude))
    return ReplayResult(tracker.strides, samples, rate, float(grid[-1] - grid[0]))


def smooth_derivative(y: np.ndarray, dt: float, half_width: int = 3) -> np.ndarray:
    """Least-squares slope over +-half_width samples (a Savitzky-Golay first derivative).

    A plain difference of recorded angles turns 0.3 deg of noise into ~20 deg/s at 100 Hz,
    enough to fake a foot-off; an IMU's gyroscope does not have that problem, so rates from the
    file are always preferred. Ends fall back to ``np.gradient``.
    """
    rate = np.gradient(y, dt)
    k = np.arange(-half_width, half_width + 1, dtype=float)
    if len(y) > 2 * half_width:
        weights = k[::-1] / (dt * float(np.sum(k * k)))
        rate[half_width:-half_width] = np.convolve(y, weights, mode="valid")
    return rate


def _sample(tracker: GaitTracker, t: float, shank: float, amplitude: float | None) -> dict:
    stance = tracker.in_stance
    normalized = tracker.desired_force_and_rate(t, shank, 0.0, 1.0)[0] if stance else 0.0
    sample = {
        "t": round(t, 6),
        "phase": "stance" if stance else "swing",
        "f_des_normalized": normalized,
    }
    if amplitude is not None:
        sample["f_des_n"] = normalized * amplitude
    return sample


def stride_json(s: StrideRecord) -> dict:
    return {
        "index": s.index,
        "t_foot_contact": s.t_foot_contact,
        "t_foot_off": s.t_foot_off,
        "theta_fc": s.theta_fc,
        "theta_fo": s.theta_fo,
        "theta_mdf": s.theta_mdf,
        "mu": s.profile.mu,
        "sigma1": s.profile.sigma1,
        "sigma2": s.profile.sigma2,
        "update_accepted": s.estimate.accepted,
        "update_note": s.estimate.reason,
    }


def result_json(
    result: ReplayResult, source: str, params: ControllerParams, body_mass_kg: float | None
) -> dict:
    doc: dict = {
        "source": source,
        "sample_rate_hz": result.sample_rate_hz,
        "duration_s": result.duration_s,
        "estimator": params.estimator.method,
        "initial_profile": {
            "mu": params.profile.mu_initial,
            "sigma1": params.profile.sigma1_initial,
            "sigma2": params.profile.sigma2_initial,
        },
        "strides": [stride_json(s) for s in result.strides],
    }
    if body_mass_kg is not None:
        doc["amplitude_n"] = params.profile.assist_fraction * body_mass_kg * GRAVITY
    if result.samples:
        doc["samples"] = result.samples
    return doc


def write_json(doc: dict, out: str | Path) -> None:
    Path(out).write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")

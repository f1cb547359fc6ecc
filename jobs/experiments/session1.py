"""``exo experiment session1``: the paper's constant-speed tracking, as a lab would run it.

The device (nominal by default) is identified over the bus once, with the wearer standing,
and the controller configured from that alone; then each activity of session 1 is walked for
two minutes (``SESSION1``), one worker each. Per activity and leg, from the per-stride figures
of ``jobs.metrics``:

* ``settle_cycles``: the first cycle from which the profile's parameters (mu, sigma1, sigma2)
  all stay within ``settled_band`` of their steady values (the median of the second half of
  the bout) for ten cycles, counted from the first cycle of walking; the paper: 9-11;
* ``rmse_percent_mean`` / ``_sd``: over the ten assisted cycles after settling (the paper's
  session-1 figure, % of the peak desired force);
* r of the desired profile against the biological moment over the true stance.

Each activity's figures are the two legs' means; ``metrics.json`` keeps both legs.
"""

from __future__ import annotations

import dataclasses
import math
import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hil.gait_model import gait_shape
from hil.rig import SIDES
from jobs.engine import simulate
from jobs.experiments.figures import PARAMETERS, plot_parameters
from jobs.experiments.protocols import (
    PAPER_RMSE,
    PAPER_SETTLE_CYCLES,
    SCORED_CYCLES,
    SESSION1,
    SESSION1_DURATION_S,
)
from jobs.experiments.study import StudyJob, run_study, study_base, write_report
from jobs.options import RunOptions


def settled_band(steady: float) -> float:
    """How close to its steady value a parameter counts as settled: 1 deg, or 5 % of it for
    the large ones (ramp descent's mu is 38 deg, 24 deg from Table S1's initial 15)."""
    return max(1.0, 0.05 * abs(steady))


def settle_cycle(strides: Sequence[dict]) -> int | None:
    """The first cycle (1-based) from which every profile parameter stays settled for the
    ten cycles that are then scored; None if no such run of cycles exists. The steady value is
    the median of the bout's second half. The last stride, the shutdown's, is left out: with
    the cable released the ankle stops yielding and its maximum dorsiflexion moves. (Over a
    two-minute bout the estimate wanders by about its band now and then: "never out again"
    would date the settling by the bout's last wobble, not by the estimator's convergence.)"""
    kept = list(strides[:-1])
    if len(kept) < 2 * SCORED_CYCLES:
        return None
    inside = np.ones(len(kept), dtype=bool)
    for name in PARAMETERS:
        values = np.array([s[name] for s in kept])
        steady = float(np.median(values[len(values) // 2 :]))
        inside &= np.abs(values - steady) <= settled_band(steady)
    for start in range(len(kept) - SCORED_CYCLES + 1):
        if inside[start : start + SCORED_CYCLES].all():
            return start + 1
    return None


def scored_after_settling(strides: Sequence[dict], settle: int | None) -> list[dict]:
    """The ten assisted cycles from the settling cycle on."""
    start = (settle or 1) - 1
    return [s for s in strides[start:] if s["assisted"]][:SCORED_CYCLES]


def run_session1(
    out_dir: Path,
    seed: int = 0,
    subject: str = "P1",
    device: str = "nominal",
    duration_s: float = SESSION1_DURATION_S,
    workers: int | None = None,
    estimator: str | None = None,
    activities: Sequence[str] = tuple(SESSION1),
) -> dict[str, Any]:
    """Identify the device, walk every activity, and return ``metrics.json``'s content."""
    base = study_base(out_dir, seed, subject, device, estimator)
    bouts = [_activity_options(base, a, duration_s) for a in activities]
    return {
        **run_study(
            base, bouts, out_dir, walk_activity, workers, "session 1", {"duration_s": duration_s}
        ),
        "paper": {"rmse_percent": PAPER_RMSE, "settle_cycles": PAPER_SETTLE_CYCLES},
    }


def _activity_options(base: RunOptions, activity: str, duration_s: float) -> RunOptions:
    """The activity at its session-1 speed and slope, for about ``duration_s`` of walking."""
    protocol = SESSION1[activity]
    opts = dataclasses.replace(
        base, activity=activity, speed=protocol.speed, slope_deg=protocol.slope_deg
    )
    # the gait model's stride at the bout's speed (no rig: building one plans its whole walk)
    stride_s = gait_shape(activity, opts.speed, opts.slope_deg).stride_time
    return dataclasses.replace(
        opts, gait_cycles=max(2 * SCORED_CYCLES + 2, round(duration_s / stride_s))
    )


def walk_activity(job: StudyJob) -> dict[str, Any]:
    """A pool's task: one activity's bout, its figures and its Fig. 6 plot."""
    sim = simulate(job.opts, job.params)
    legs = {}
    for side in SIDES:
        strides = sim.strides(side)
        settle = settle_cycle(strides)
        scored = scored_after_settling(strides, settle)
        rmse = [s["rmse_percent"] for s in scored]
        legs[side] = {
            "settle_cycles": settle,
            "rmse_percent_mean": statistics.fmean(rmse) if rmse else None,
            "rmse_percent_sd": statistics.pstdev(rmse) if rmse else None,
            "scored_cycles": len(rmse),
            "pearson_r": _mean([s["r_desired"] for s in scored]),
            "r_delivered": _mean([s["r_delivered"] for s in scored]),
            "per_cycle": {k: [s[k] for s in strides] for k in (*PARAMETERS, "rmse_percent")},
        }
    _plot_activity(job, sim)
    return {
        "speed": job.opts.speed,
        "slope_deg": SESSION1[job.activity].slope_deg,
        "gait_cycles": job.opts.gait_cycles,
        "fault": sim.fault,
        **{key: _legs_mean(legs, key) for key in _SUMMARY_KEYS},
        "legs": legs,
    }


_SUMMARY_KEYS = ("rmse_percent_mean", "rmse_percent_sd", "settle_cycles", "pearson_r")


def _mean(values: Sequence[float | None]) -> float | None:
    kept = [v for v in values if v is not None and math.isfinite(v)]
    return statistics.fmean(kept) if kept else None


def _legs_mean(legs: dict[str, dict], key: str) -> float | None:
    values = [leg[key] for leg in legs.values()]
    if any(v is None for v in values):
        return None
    mean = statistics.fmean(values)
    return math.ceil(mean) if key == "settle_cycles" else mean


def _plot_activity(job: StudyJob, sim) -> None:
    from jobs.plots import plot_left_leg

    plot_left_leg(
        sim.ctrl,
        sim.truth,
        job.out_dir / f"fig6_{job.activity}.png",
        title=f"session 1, {job.activity} {job.opts.speed} m/s (left leg)",
    )


def format_report(report: dict[str, Any]) -> str:
    """report.md: our figures beside the paper's."""
    ident = report["identification"]["identified"]
    lines = [
        "# Session 1: tracking at constant speed",
        "",
        f"Subject {report['subject']}, {100 * report['assist']:.0f} % BW, about "
        f"{report['duration_s']:.0f} s of each activity, seed {report['seed']}, device "
        f"'{report['device']['name']}' identified over the bus (K_all "
        f"{ident['k_all_n_per_mm']:.2f} N/mm, loop delay {ident['loop_delay_ms']:.2f} ms, "
        f"bandwidth {ident['drive_bandwidth_hz']:.1f} Hz, B "
        f"{report['identification']['admittance_b']:.3f} N s/mm).",
        "",
        "| activity | speed, slope | RMSE % (ten cycles after settling) | paper | settled after "
        "(cycles) | paper | r (desired vs moment) | fault |",
        "|---|---|---|---|---|---|---|---|",
    ]
    low, high = report["paper"]["settle_cycles"]
    for activity, row in report["activities"].items():
        paper_mean, paper_sd = report["paper"]["rmse_percent"][activity]
        rmse = (
            f"{row['rmse_percent_mean']:.2f} +- {row['rmse_percent_sd']:.2f}"
            if row["rmse_percent_mean"] is not None
            else "-"
        )
        r = f"{row['pearson_r']:.3f}" if row["pearson_r"] is not None else "-"
        lines.append(
            f"| {activity} | {row['speed']:g} m/s, {row['slope_deg']:+g} deg | {rmse} | "
            f"{paper_mean:.2f} +- {paper_sd:.2f} | {row['settle_cycles'] or '-'} | "
            f"{low}-{high} | {r} | {row['fault'] or ''} |"
        )
    lines += [
        "",
        "RMSE: measured (load cell) against desired cable force over the controller's stance,",
        "in percent of the peak desired force, per cycle; mean +- SD over the ten assisted",
        "cycles from the settling cycle on, then the two legs' mean. Settled: every profile",
        "parameter within 1 deg (5 % for the large ones) of its steady value (the median of the",
        "bout's second half) for ten cycles from that one, counted from the first cycle of",
        "walking (five of them silent). The rig is not a person:",
        "its device is drawn from stated ranges (`hil/device.py`), not the paper's suit.",
        "",
        "Figures: `fig6_<activity>.png` (Fig. 6: desired and measured force over gait percent",
        "and over shank angle, left leg), `parameters.png` (Figs. S9-S12: mu, sigma1, sigma2",
        "over the cycles, the settling cycle dashed).",
        "",
    ]
    return "\n".join(lines)


def write_outputs(report: dict[str, Any], out_dir: Path) -> None:
    write_report(report, format_report(report), out_dir)
    plot_parameters(
        {
            activity: (
                {side: row["legs"][side]["per_cycle"] for side in SIDES},
                [row["settle_cycles"]],
            )
            for activity, row in report["activities"].items()
        },
        out_dir / "parameters.png",
    )

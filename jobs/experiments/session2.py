"""``exo experiment session2``: treadmill speed perturbations, as Data File S3 runs them.

Each bout: sixty gait cycles of LW, RA and RD at 1.2 m/s and of LR at 2.2 m/s (the program's
``BSpeed``), four +-80 % belt perturbations timed by the program's own rules
(``hil.plant.data_file_s3``: the cycles, the onset at 15 % of the previous period after the
left leg's stance signal, the 0.12 s lead, the treadmill's lag). The device is identified
over the bus first (``jobs.experiments.study``). Per cycle and leg: r of the shank-angle
profile against the biological moment over the true stance, the profile the controller ran
(``r_shank``) and Eq. 1 at the true shank angle with the cycle's parameters
(``r_shank_true``); each cycle is forward, backward or unperturbed by the perturbation whose
onset falls in it (the left leg is the one the program times; the right leg's cycle holding
the same onset is the other leg's).

**What the rig can and cannot say.** The emulated leg advances its stance with the belt and
its moment follows the stance: a backward perturbation stretches the stance in time but not
in shank angle. A shank-angle profile is in step with such a leg by construction, so on the
rig session 2 tests the estimator's and the events' robustness to the perturbations, not the
paper's physiological claim that the moment follows the shank angle in people.

**The time-based baseline** (``r_time``; LW, LR and RA, none for RD as in the paper): the
four-parameter curve of ``jobs.experiments.time_based`` over the percent of the cycle a
time-based controller estimates from its own detected heel strikes and the mean duration of
the previous strides, with the published timings cited there, correlated with the same moment
over the same stance.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hil.rig import SIDES
from jobs.engine import simulate
from jobs.experiments.protocols import PAPER_R, SESSION3_NOTE, Activity
from jobs.experiments.study import (
    StudyJob,
    perturbed_bouts,
    run_study,
    study_base,
    write_report,
)
from jobs.experiments.time_based import TIMINGS, DetectedStride, time_based_curve
from jobs.metrics import _pearson

#: MainProgram_session2.m: BSpeed 1.2 m/s for walking (LW, RA, RD), 2.2 m/s for running; the
#: ramps on a 10 deg incline (RD with the belt reversed: descent)
SESSION2 = {
    "LW": Activity(1.2, 0.0),
    "LR": Activity(2.2, 0.0),
    "RA": Activity(1.2, 10.0),
    "RD": Activity(1.2, -10.0),
}
GAIT_CYCLES = 60  # End_cycle
KINDS = ("forward", "backward", "unperturbed")
#: the paper's session-2 means: shank-angle r 0.92 overall; time-based r 0.86 under forward
#: and 0.57 under backward perturbations
PAPER_R_TIME = {"forward": 0.86, "backward": 0.57}


def run_session2(
    out_dir: Path,
    seed: int = 0,
    subject: str = "P1",
    device: str = "nominal",
    workers: int | None = None,
    estimator: str | None = None,
    activities: Sequence[str] = tuple(SESSION2),
    gait_cycles: int = GAIT_CYCLES,
) -> dict[str, Any]:
    base = study_base(out_dir, seed, subject, device, estimator)
    bouts = perturbed_bouts(base, SESSION2, activities, gait_cycles, "session2")
    return {
        **run_study(
            base, bouts, out_dir, perturbed_bout, workers, "session 2", {"gait_cycles": gait_cycles}
        ),
        "time_based": {a: TIMINGS[a].source for a in activities if a in TIMINGS},
        "paper": {"r_shank_mean": PAPER_R, "r_time": PAPER_R_TIME},
    }


def perturbed_bout(job: StudyJob) -> dict[str, Any]:
    """A pool's task: one activity's sixty cycles with the program's perturbations."""
    sim = simulate(job.opts, job.params)
    timing = TIMINGS.get(job.activity)
    legs = {}
    for side in SIDES:
        strides = [s for s in sim.strides(side) if s["assisted"]]
        keys = {"r_shank": "r_desired", "r_shank_true": "pearson_r"}
        if timing is not None:
            for s, (r, lag_ms) in zip(strides, _r_time(sim, side, strides), strict=True):
                s["r_time"], s["time_peak_lag_ms"] = r, lag_ms
            keys |= {"r_time": "r_time", "time_peak_lag_ms": "time_peak_lag_ms"}
        legs[side] = {
            kind: {
                key: [s[field] for s in strides if _kind(s) == kind] for key, field in keys.items()
            }
            for kind in KINDS
        }
    _plot_fig7(job, sim)
    perturbations = [
        {"onset_s": t, "kind": kind, "cycle": cycle} for t, kind, cycle in sim.rig.treadmill.events
    ]
    return {
        "speed": job.opts.speed,
        "slope_deg": job.opts.slope_deg,
        "fault": sim.fault,
        "time_based": timing.source if timing else None,
        "perturbations": perturbations,
        **legs["left"],  # the perturbed leg: issue 11's keys
        "legs": legs,
    }


def time_based_profile(sim, side: str) -> np.ndarray | None:
    """The time-based baseline over the controller's log times, from the controller's own
    detected strides (what a time-based controller would know); None where the activity has
    no published timing (RD)."""
    timing = TIMINGS.get(sim.rig.config.activity)
    if timing is None:
        return None
    detected = [
        DetectedStride(s.t_foot_contact, s.t_foot_off) for s in sim.exo.legs[side].tracker.strides
    ]
    return time_based_curve(sim.ctrl["t"], detected, timing)


def _r_time(sim, side: str, strides: list[dict]) -> list[tuple[float, float]]:
    """Per stride: r of the time-based profile against the moment over the true stance, and
    how late its peak comes after the moment's (ms): the reading that says why r moves."""
    curve = time_based_profile(sim, side)
    t, truth = sim.ctrl["t"], sim.truth
    out = []
    for s in strides:
        stance = _true_stance(sim, s)
        ts = t[stance]
        moment = np.interp(ts, truth["t"], truth[f"{side}_moment"])
        lag_ms = 1000.0 * float(ts[np.argmax(curve[stance])] - ts[np.argmax(moment)])
        out.append((_pearson(curve[stance], moment), lag_ms))
    return out


def _true_stance(sim, stride: dict) -> np.ndarray:
    """The controller log's samples within the stride's true stance (``leg_strides``' heel
    strike to foot-off of the emulated leg)."""
    t = sim.ctrl["t"]
    return (t >= stride["t_foot_contact"]) & (t <= stride["t_foot_off"])


def _kind(stride: dict) -> str:
    return stride["perturbation"] or "unperturbed"


def _plot_fig7(job: StudyJob, sim) -> None:
    """Fig. 7 in spirit: the left leg's perturbed stances, the biological moment, the
    controller's desired force and the time-based baseline, each normalised by its own
    maximum, over the stance time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ctrl, truth = sim.ctrl, sim.truth
    baseline = time_based_profile(sim, "left")
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for ax, kind in zip(axes, ("forward", "backward"), strict=True):
        for s in sim.strides("left"):
            if s["perturbation"] != kind:
                continue
            stance = _true_stance(sim, s)
            t = ctrl["t"][stance]
            ms = 1000.0 * (t - s["t_foot_contact"])
            moment = np.interp(t, truth["t"], truth["left_moment"])
            curves = [(moment, "k"), (ctrl["left_f_des"][stance], "tab:red")]
            if baseline is not None:
                curves.append((baseline[stance], "tab:blue"))
            for curve, color in curves:
                ax.plot(ms, curve / max(curve.max(), 1e-9), color=color, lw=1.2)
        ax.set(title=f"{kind} perturbation", xlabel="time from heel strike (ms)")
    axes[0].set_ylabel("normalised (own maximum)")
    axes[0].plot([], [], color="k", label="biological moment")
    axes[0].plot([], [], color="tab:red", label="shank-angle profile (desired force)")
    if baseline is not None:
        axes[0].plot([], [], color="tab:blue", label="time-based profile")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"session 2, {job.activity} {job.opts.speed} m/s (left leg)")
    fig.tight_layout()
    fig.savefig(job.out_dir / f"fig7_{job.activity}.png", dpi=110)
    plt.close(fig)


def _mean_text(values: Sequence[float | None], digits: int = 3) -> str:
    kept = [v for v in values if v is not None]
    return f"{statistics.fmean(kept):.{digits}f} (n {len(kept)})" if kept else "-"


_COLUMNS = (
    ("left", "forward"),
    ("left", "backward"),
    ("left", "unperturbed"),
    ("right", "forward"),
    ("right", "backward"),
)


def _r_table(report: dict[str, Any], key: str) -> list[str]:
    lines = [
        "| activity | perturbations (cycle) | left forward | left backward | left unperturbed "
        "| right forward | right backward | fault |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for activity, row in report["activities"].items():
        text = ", ".join(f"{p['kind'][0]}{p['cycle']}" for p in row["perturbations"])
        cells = [_mean_text(row["legs"][side][kind].get(key, [])) for side, kind in _COLUMNS]
        lines.append(f"| {activity} | {text} | {' | '.join(cells)} | {row['fault'] or ''} |")
    return lines


def _overall(report: dict[str, Any], key: str, kind: str) -> str:
    rows = report["activities"].values()
    return _mean_text([r for row in rows for r in row["legs"]["left"][kind].get(key, [])])


def format_report(report: dict[str, Any]) -> str:
    lines = [
        "# Session 2: treadmill speed perturbations (Data File S3's protocol)",
        "",
        f"Subject {report['subject']}, {100 * report['assist']:.0f} % BW, "
        f"{report['gait_cycles']} gait cycles per bout, seed {report['seed']}, device "
        f"'{report['device']['name']}' identified over the bus.",
        "",
        "Pearson r over the true stance against the biological moment, mean over the assisted",
        "cycles (left leg: the perturbed one; right: its cycle holding the same onset).",
        "",
        "**Shank-angle profile** (the desired force the controller ran; paper: mostly above",
        "0.90, mean 0.92):",
        "",
        *_r_table(report, "r_shank"),
        "",
        "**Time-based profile** (paper: mean 0.86 under forward, 0.57 under backward",
        "perturbations; none for RD):",
        "",
        *_r_table(report, "r_time"),
        "",
        "Left leg over all activities: shank-angle r forward "
        f"{_overall(report, 'r_shank', 'forward')}, backward "
        f"{_overall(report, 'r_shank', 'backward')}; time-based r forward "
        f"{_overall(report, 'r_time', 'forward')}, backward "
        f"{_overall(report, 'r_time', 'backward')}, unperturbed "
        f"{_overall(report, 'r_time', 'unperturbed')}.",
        "",
        "The time-based peak after the moment's peak, ms, mean over the left leg's cycles:",
        "",
        "| activity | forward | backward | unperturbed |",
        "|---|---|---|---|",
        *[
            f"| {a} | "
            + " | ".join(_mean_text(row[kind].get("time_peak_lag_ms", []), 0) for kind in KINDS)
            + " |"
            for a, row in report["activities"].items()
            if row["time_based"]
        ],
        "",
        "**Why the time-based r moves as it does on the rig.** The published timings were",
        "optimised for metabolic benefit, not to mimic the moment: in unperturbed cycles their",
        "peak comes after the emulated moment's (the lag above). A forward perturbation",
        "shortens the stance and brings the moment's peak earlier, further from the",
        "time-based peak; a backward one stretches the stance and delays the moment's peak to",
        "or past the time-based peak, which makes up for part of the profile's loss of step.",
        "Where the backward r does not fall below the unperturbed one, this is why: a finding",
        "of the rig with these timings, not tuned away.",
        "",
        "Time-based timings (`jobs/experiments/time_based.py` cites them and what was added):",
        "",
        *[f"- {activity}: {source}" for activity, source in report["time_based"].items()],
        "",
        "**What the rig can say.** The emulated leg advances its stance with the belt and its",
        "moment follows the stance, so a shank-angle profile is in step with it by",
        "construction: on the rig, session 2 tests the estimator's and the events' robustness",
        "to the perturbations, and the time-based method's loss of step when a cycle is not",
        "as long as the ones before it, not the paper's physiological claim that the moment",
        "follows the shank angle in people.",
        "",
        "Figures: `fig7_<activity>.png` (Fig. 7: the perturbed stances' moment, the",
        "shank-angle profile and the time-based one).",
        "",
        SESSION3_NOTE,
        "",
    ]
    return "\n".join(lines)


def write_outputs(report: dict[str, Any], out_dir: Path) -> None:
    write_report(report, format_report(report), out_dir)

"""``exo experiment speed-change``: the supplementary test of Fig. S8 and Figs. S9-S12.

The paper's protocol (Supplementary Materials and Methods): each activity for forty gait
cycles; the belt slowed by 50 % at 0.5 m/s^2, then back to its speed at the same rate, at
randomised cycles at least five cycles apart (``hil.plant.treadmill``, ``--perturb slow``).
The speeds and slopes are session 1's. The device is identified over the bus first
(``jobs.experiments.study``). Per cycle of the left leg (the one the treadmill's schedule follows)
and of the right: mu, sigma1, sigma2 in force during the cycle, r of that profile at the true
shank angle against the biological moment over the stance (``r_shank``; every cycle, silent
ones too) and r of the desired force as the controller ran it (``r_desired``, assisted
cycles), and the mean belt speed of the cycle.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hil.rig import SIDES
from jobs.engine import simulate
from jobs.experiments.figures import PARAMETERS, plot_parameters
from jobs.experiments.protocols import SESSION1
from jobs.experiments.study import (
    StudyJob,
    perturbed_bouts,
    run_study,
    study_base,
    write_report,
)

GAIT_CYCLES = 40


def run_speed_change(
    out_dir: Path,
    seed: int = 0,
    subject: str = "P1",
    device: str = "nominal",
    workers: int | None = None,
    estimator: str | None = None,
    activities: Sequence[str] = tuple(SESSION1),
    gait_cycles: int = GAIT_CYCLES,
) -> dict[str, Any]:
    base = study_base(out_dir, seed, subject, device, estimator)
    bouts = perturbed_bouts(base, SESSION1, activities, gait_cycles, "slow")
    return run_study(
        base,
        bouts,
        out_dir,
        walk_with_speed_changes,
        workers,
        "speed change",
        {"gait_cycles": gait_cycles},
    )


def walk_with_speed_changes(job: StudyJob) -> dict[str, Any]:
    """A pool's task: one activity's forty cycles with the belt's slow changes."""
    sim = simulate(job.opts, job.params)
    truth = sim.truth
    legs = {}
    for side in SIDES:
        strides = sim.strides(side)
        legs[side] = {
            **{name: [s[name] for s in strides] for name in PARAMETERS},
            "r_shank": [s["pearson_r"] for s in strides],
            "r_desired": [s["r_desired"] for s in strides],
            "belt_speed": [_mean_belt(truth, s) for s in strides],
            "t_foot_contact": [s["t_foot_contact"] for s in strides],
        }
    changes = [
        {"t": t, "kind": kind, "left_cycle": _cycle_at(legs["left"]["t_foot_contact"], t)}
        for t, kind, _ in sim.rig.treadmill.events
    ]
    return {
        "speed": job.opts.speed,
        "slope_deg": SESSION1[job.activity].slope_deg,
        "fault": sim.fault,
        "changes": changes,
        **legs["left"],  # issue 11's keys: the left leg's per-cycle lists
        "legs": legs,
    }


def _mean_belt(truth: dict[str, np.ndarray], stride: dict) -> float:
    a = stride["t_foot_contact"]
    inside = (truth["t"] >= a) & (truth["t"] < a + stride["duration"])
    return float(np.mean(truth["belt_speed"][inside]))


def _cycle_at(contacts: Sequence[float], t: float) -> int | None:
    """The 1-based cycle that ``t`` falls in (None before the first contact)."""
    k = int(np.searchsorted(np.asarray(contacts), t, side="right"))
    return k or None


def format_report(report: dict[str, Any]) -> str:
    lines = [
        "# Slow belt-speed changes (Fig. S8, Figs. S9-S12)",
        "",
        f"Subject {report['subject']}, {100 * report['assist']:.0f} % BW, "
        f"{report['gait_cycles']} gait cycles per activity, seed {report['seed']}, device "
        f"'{report['device']['name']}' identified over the bus. The belt slows by 50 % at "
        "0.5 m/s^2 and returns at the same rate, at random cycles at least five apart.",
        "",
        "| activity | belt changes (left cycle) | mu before / slow / after, deg | "
        "r_shank before / slow / after | fault |",
        "|---|---|---|---|---|",
    ]
    for activity, row in report["activities"].items():
        cycles = [c["left_cycle"] for c in row["changes"]]
        text = ", ".join(f"{c['kind']} {c['left_cycle']}" for c in row["changes"])
        mu = _phases(row["mu"], cycles)
        r = _phases(row["r_shank"], cycles)
        lines.append(
            f"| {activity} | {text} | {_triple(mu, '.1f')} | {_triple(r, '.2f')} | "
            f"{row['fault'] or ''} |"
        )
    lines += [
        "",
        "Before: the five settled cycles before the belt slows; slow: the cycles from three",
        "after the slow-down to the speed-up; after: from three after the speed-up on. The",
        "paper shows the adaptation qualitatively (Figs. S9-S12; a slower walk extends the",
        "stance and delays the moment's peak in time). Below 2 m/s the running bout keeps the",
        "slowest recorded run's gait (2 m/s, Hamner 2013), its stance progressing with the",
        "belt. `parameters.png`: every cycle, both legs, the belt speed below, the changes",
        "dashed.",
        "",
    ]
    return "\n".join(lines)


def _phases(values: Sequence[float], cycles: Sequence[int | None]) -> list[float | None]:
    """Means of a per-cycle list before, during and after the slow phase."""
    if len(cycles) < 2 or None in cycles:
        return [None, None, None]
    down, up = cycles[0], cycles[1]
    spans = [(down - 6, down - 1), (down + 2, up - 1), (up + 2, len(values))]
    out: list[float | None] = []
    for a, b in spans:
        part = [v for v in values[max(a, 0) : b] if v is not None]
        out.append(float(np.mean(part)) if part else None)
    return out


def _triple(values: Sequence[float | None], spec: str) -> str:
    return " / ".join("-" if v is None else format(v, spec) for v in values)


def write_outputs(report: dict[str, Any], out_dir: Path) -> None:
    write_report(report, format_report(report), out_dir)
    panels = {
        activity: (
            {side: row["legs"][side] for side in SIDES},
            [c["left_cycle"] for c in row["changes"]],
        )
        for activity, row in report["activities"].items()
    }
    belt = {a: row["legs"]["left"]["belt_speed"] for a, row in report["activities"].items()}
    plot_parameters(panels, out_dir / "parameters.png", belt=belt)

"""What every study of the paper's protocols shares: one identification of the device over the
bus before anyone walks, and the controller configured from that alone."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from firmware_py.master.identify import identified_params
from firmware_py.params import ControllerParams
from hil.device import device_json
from jobs.experiments.protocols import SESSION1_ASSIST, Activity
from jobs.identify import identification_truth, identify_on_rig
from jobs.options import RunOptions, controller_params, rig_config
from jobs.sweep import run_jobs


class ExperimentError(RuntimeError):
    """A study that cannot run (its device's identification failed), with the reason."""


def identify_for_study(base: RunOptions) -> tuple[ControllerParams, dict[str, Any]]:
    """Identify ``base``'s device with the wearer standing; the controller's parameters from
    it, and what the report records of the device and its identification."""
    configured = controller_params(base)
    ident = identify_on_rig(base, configured)
    if ident.device is None:
        raise ExperimentError(f"identification of the device failed: {ident.fault}")
    device = rig_config(base).device
    record = {
        "device": device_json(device, configured.subject.lever_arm_mm),
        "identification": {
            "identified": dataclasses.asdict(ident.device),
            "admittance_b": ident.admittance_b,
            "truth": identification_truth(device, configured),
        },
    }
    return identified_params(configured, ident), record


@dataclass(frozen=True)
class StudyJob:
    """One bout of a study, as a pool's task takes it (``jobs.sweep.run_jobs``)."""

    activity: str
    opts: RunOptions
    params: ControllerParams
    out_dir: Path


def study_base(
    out_dir: Path, seed: int, subject: str, device: str, estimator: str | None = None
) -> RunOptions:
    """A study's folder, made, and the options every bout starts from: the device, the
    subject and the seed at session 1's assistance, and the gait estimator (None: the
    paper's)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    return RunOptions(
        device=device, seed=seed, subject=subject, assist=SESSION1_ASSIST, estimator=estimator
    )


def run_study(
    base: RunOptions,
    bouts: Sequence[RunOptions],
    out_dir: Path,
    task: Callable[[StudyJob], dict[str, Any]],
    workers: int | None,
    progress: str,
    settings: Mapping[str, Any],
) -> dict[str, Any]:
    """Identify ``base``'s device, walk every bout with the identified controller (``task``
    in a pool), and the report's common part: who walked, the study's ``settings``, the
    device and its identification, each activity's results."""
    params, record = identify_for_study(base)
    jobs = [StudyJob(opts.activity, opts, params, out_dir) for opts in bouts]
    results = run_jobs(jobs, workers, task=task, progress=progress)
    return {
        "seed": base.seed,
        "subject": base.subject,
        "assist": base.assist,
        "estimator": params.estimator.method,
        **settings,
        **record,
        "activities": {job.activity: r for job, r in zip(jobs, results, strict=True)},
    }


def perturbed_bouts(
    base: RunOptions,
    protocols: Mapping[str, Activity],
    activities: Sequence[str],
    gait_cycles: int,
    perturb: str,
) -> list[RunOptions]:
    """One bout per activity at its protocol's speed and slope, under the treadmill protocol
    ``perturb``; each bout its own seed, so its own randomised cycles (and walk)."""
    return [
        dataclasses.replace(
            base,
            seed=base.seed + k,
            activity=activity,
            speed=protocols[activity].speed,
            slope_deg=protocols[activity].slope_deg,
            gait_cycles=gait_cycles,
            perturb=perturb,
        )
        for k, activity in enumerate(activities)
    ]


def write_report(report: dict[str, Any], text: str, out_dir: Path) -> None:
    """A study's ``metrics.json`` and its ``report.md``."""
    (out_dir / "metrics.json").write_text(json.dumps(report, indent=1) + "\n")
    (out_dir / "report.md").write_text(text)

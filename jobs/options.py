"""What one run of the rig with the controller is: the options, and what they make (the
controller's parameters as its process loads them, the emulated rig)."""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path

from firmware_py.config import EMULATED_RIG_CONFIG, load_config, packaged_config
from firmware_py.params import SUBJECTS, ControllerParams, EstimatorParams
from hil.device import resolve_device
from hil.faults import parse_fault
from hil.rig import Rig, RigConfig


@dataclass(frozen=True)
class RunOptions:
    activity: str = "LW"
    speed: float = 1.33
    gait_cycles: int = 30
    subject: str = "P1"
    assist: float = 0.15
    seed: int = 0
    out_dir: Path = Path("runs/latest")
    can: str | None = None  # None: separate processes, the HIL serving the local hub
    realtime: bool = False
    vendor_dcf: Path | None = None  # run the drive emulators on Elmo's own dictionary
    perturb: str = "none"  # none, forward, backward, both (session 2), slow (Fig. S8)
    viz: bool = False  # a live Rerun listener on the bus (run.rrd; a viewer with a display)
    rrd: bool = False  # run.rrd from the bus log after the run
    slope_deg: float | None = None  # None: the activity's own (RA +10, RD -10 deg)
    config: Path | None = None  # controller TOML; None: the emulated rig's (EMULATED_RIG_CONFIG)
    stand_s: float = 5.0  # standing still before the first step (calibration, pretension)
    cpu: int | None = None  # lock-step over processes: the CPU they share (None: the first)
    device: str = "nominal"  # the emulated device: nominal, random (from the seed), FILE.toml
    identify: bool = True  # identify the device over the bus first (unless config has one)
    faults: tuple[str, ...] = ()  # injected faults, NAME[:ARG][@T] (hil.faults)
    estimator: str | None = None  # paper or refined; None: the configuration's (paper)


def controller_config(opts: RunOptions) -> Path:
    return opts.config or packaged_config(EMULATED_RIG_CONFIG)


def controller_params(opts: RunOptions) -> ControllerParams:
    """The controller's parameters as its process will load them."""
    params = load_config(controller_config(opts))
    estimator = params.estimator if opts.estimator is None else EstimatorParams(opts.estimator)
    return dataclasses.replace(
        params,
        subject=SUBJECTS[opts.subject],
        profile=dataclasses.replace(params.profile, assist_fraction=opts.assist),
        estimator=estimator,
    )


def rig_config(opts: RunOptions) -> RigConfig:
    return RigConfig(
        activity=opts.activity,
        speed=opts.speed,
        slope_deg=opts.slope_deg,
        gait_cycles=opts.gait_cycles,
        subject=SUBJECTS[opts.subject],
        seed=opts.seed,
        perturb=opts.perturb,
        stand_s=opts.stand_s,
        device=resolve_device(opts.device, opts.seed),
        faults=tuple(parse_fault(text) for text in opts.faults),
    )


def make_rig(opts: RunOptions) -> Rig:
    return Rig(rig_config(opts))


def usable_cpus() -> list[int]:
    """The CPUs this process may run on, in order."""
    return sorted(os.sched_getaffinity(0))

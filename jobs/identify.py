"""``exo identify`` on the rig: the wearer stands in the emulated suit while the controller
excites it over the bus (``firmware_py.master.identify``), on the in-process engine.

The rig here is the device the walk will use (the same draw), with its person standing: what a
lab does with its own suit before anyone walks in it. Only what came over the bus reaches the
controller's configuration; ``identification_truth`` states the device's own values beside it,
for the reports and the tests, never for the controller.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np

from firmware_py.core.identification import ONSET_FORCE_N
from firmware_py.master.identify import (
    FIT_LOW_FORCE_N,
    IDENTIFY_MAX_S,
    Identification,
    identify_session,
)
from firmware_py.params import ControllerParams
from hil.device import Device
from hil.plant.cable import CableParams
from hil.rig import Rig
from jobs.engine import run_engine
from jobs.options import RunOptions, rig_config


def standing_rig(opts: RunOptions) -> Rig:
    """The run's device and person, standing for as long as an excitation may take."""
    # the bench session before the walk: the walk's faults are not injected in it
    config = dataclasses.replace(
        rig_config(opts), gait_cycles=0, stand_s=IDENTIFY_MAX_S + 10.0, faults=()
    )
    return Rig(config)


def identify_on_rig(
    opts: RunOptions, params: ControllerParams, log: Callable[[str], None] = lambda _: None
) -> Identification:
    """Boot, excite, estimate: the controller's side of the bus only sees frames."""
    rig = standing_rig(opts)
    run = run_engine(
        rig,
        params,
        IDENTIFY_MAX_S,
        drive_od=opts.vendor_dcf,
        log=log,
        session=lambda bus: identify_session(bus, params, log),
    )
    assert isinstance(run.result, Identification)
    return run.result


def identification_truth(device: Device, params: ControllerParams) -> dict:
    """The device's own values for what identification estimates (reports and tests only)."""
    cable = device.for_lever_arm(params.subject.lever_arm_mm)
    slope, intercept = true_line(cable, FIT_LOW_FORCE_N, params.amplitude_n)
    return {
        "k_all_n_per_mm": slope,  # the K_all the identification should find
        "secant_stiffness_n_per_mm": cable.secant_stiffness_n_per_mm,
        "slack_mm": cable.slack_mm,  # the toe's length (the device's parameter)
        # what the identification's slack measures: from the onset force to the line's zero
        "take_up_mm": -intercept / slope - cable.stretch_for_force(ONSET_FORCE_N),
        "delay_ms": device.drive.command_delay_ms + 1.0,  # + the SYNC period (see the fit)
        "bandwidth_hz": device.drive.velocity_bandwidth_hz,
    }


def true_line(cable: CableParams, low_n: float, high_n: float) -> tuple[float, float]:
    """The least-squares line (slope N/mm, intercept N) of the suit's true curve, without
    hysteresis, over a force range sampled at equal force steps, as the identification
    samples it."""
    forces = np.linspace(low_n, high_n, 60)
    stretch = np.array([cable.stretch_for_force(f) for f in forces])
    slope, intercept = np.polyfit(stretch, forces, 1)
    return float(slope), float(intercept)


def identify_device(opts: RunOptions, out_path: Path | None) -> dict:
    """``exo identify``: identify ``opts``'s device, write the configuration to ``out_path``
    (the base configuration with the ``[device]`` table), and report the estimates beside the
    device's truth."""
    from firmware_py.config import read_config_data
    from firmware_py.master.identify import identified_config_text
    from jobs.options import controller_config, controller_params

    base_path = controller_config(opts)
    base = read_config_data(base_path)
    params = controller_params(opts)
    ident = identify_on_rig(opts, params)
    device = rig_config(opts).device
    truth = identification_truth(device, params)
    report: dict = {
        "fault": ident.fault,
        "device": device.name,
        "base_config": str(base_path),
        "simulated_s": ident.simulated_s,
        "truth": truth,
        "legs": {side: dataclasses.asdict(leg) for side, leg in ident.legs.items()},
        "identified": dataclasses.asdict(ident.device) if ident.device else None,
        "admittance_b": ident.admittance_b,
    }
    if ident.fault is None and out_path is not None:
        out_path.parent.mkdir(parents=True, exist_ok=True)
        out_path.write_text(identified_config_text(base, ident, str(base_path)))
    report["summary"] = format_identification(report)
    return report


def format_identification(report: dict) -> str:
    if report["fault"]:
        return f"identification of {report['device']}: FAILED ({report['fault']})"
    d, t = report["identified"], report["truth"]
    rows = [
        ("K_all, N/mm", d["k_all_n_per_mm"], t["k_all_n_per_mm"]),
        ("slope at the top, N/mm", d["k_peak_n_per_mm"], None),
        ("take-up (slack), mm", d["slack_mm"], t["take_up_mm"]),
        ("loop delay, ms", d["loop_delay_ms"], t["delay_ms"]),
        ("drive bandwidth, Hz", d["drive_bandwidth_hz"], t["bandwidth_hz"]),
        ("drive damping", d["drive_damping"], None),
    ]
    lines = [
        f"identification of the {report['device']} device over the bus, "
        f"{report['simulated_s']:.1f} s standing",
        f"{'':26s} {'identified':>10s} {'device':>8s}",
    ]
    for name, found, true in rows:
        true_text = f"{true:8.2f}" if true is not None else f"{'':8s}"
        lines.append(f"{name:26s} {found:10.2f} {true_text}")
    margin, b = d["phase_margin_deg"], report["admittance_b"]
    lines.append(f"B for a {margin:g} deg phase margin: {b:.3f} N s/mm")
    return "\n".join(lines)

"""``exo identify``'s session on the bus: boot, excite both legs' cables with the wearer
standing, stop, estimate the device (``firmware_py.core.identification``).

The master is the run loop of ``firmware_py.master.runtime`` (the same boot, SYNC, PDOs,
heartbeat and supervision), stepping the excitation instead of the assistance and recording
its samples instead of the gait's telemetry. The identified values go into a controller
configuration (``identified_config_text``): a ``[device]`` table with what was measured, and
``[stance]`` ``k_all`` and ``admittance_b`` derived from it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import can
import canopen

from firmware_py.canbus import plan
from firmware_py.config import DERIVED_FROM_DEVICE, dump_config, stance_from_device
from firmware_py.core.exo import SIDES
from firmware_py.core.identification import (
    PHASE_MARGIN_DEG,
    CableExcitation,
    ExcitationParams,
    IdentificationError,
    LegIdentification,
    Phase,
    admittance_for_device,
    identify_leg,
)
from firmware_py.core.leg import DriveFeedback, LegCommand
from firmware_py.core.supervisor import Mode
from firmware_py.master.app import boot_network
from firmware_py.master.boot import BootError
from firmware_py.master.runtime import ControllerMaster
from firmware_py.params import ControllerParams, DeviceModel

IDENTIFY_MAX_S = 60.0  # simulated (lock-step) or wall seconds an excitation may take
FIT_LOW_FORCE_N = 10.0
TOP_FORCE_MARGIN = 1.1  # the ramps go this far beyond the configured peak assistance


class IdentificationCore:
    """Both legs' excitations behind the interface the run loop steps (``ExoController``'s)."""

    def __init__(self, params: ControllerParams, excitation: ExcitationParams) -> None:
        self.legs = {s: CableExcitation(excitation, params.supervisor) for s in SIDES}
        self.fault: str | None = None
        self.t = 0.0  # the last period stepped

    def on_imu(self, side: str, kin) -> None:
        return None  # standing: the IMUs only calibrate (the master does that)

    def step(self, t: float, feedback: dict[str, DriveFeedback]) -> dict[str, LegCommand]:
        self.t = t
        commands = {}
        for side, leg in self.legs.items():
            speed = leg.step(t, feedback[side])
            if leg.fault is not None and self.fault is None:
                self.trip(f"{side} leg: {leg.fault}", t, "identification")
            enabled = leg.phase not in (Phase.DONE, Phase.FAULT)
            mode = Mode.PRETENSION if enabled else (Mode.FAULT if leg.fault else Mode.DONE)
            commands[side] = LegCommand(speed if enabled else 0.0, enabled, mode, False)
        return commands

    def trip(self, reason: str, t: float, source: str) -> None:
        self.fault = self.fault or f"{source}: {reason} (t = {t:.3f} s)"
        for leg in self.legs.values():
            leg.fault = leg.fault or reason
            leg.phase = Phase.FAULT

    def request_shutdown(self) -> None:
        self.trip("the excitation took too long", self.t, "identification")

    @property
    def done(self) -> bool:
        return all(leg.done for leg in self.legs.values())


class IdentificationMaster(ControllerMaster):
    """The run loop without the gait's telemetry: the excitation records its own samples."""

    def _report(self, feedback, commands) -> None:
        return None


@dataclass
class Identification:
    fault: str | None
    legs: dict[str, LegIdentification]
    device: DeviceModel | None
    simulated_s: float

    @property
    def admittance_b(self) -> float | None:
        """Eq. 10's B for the identified device, as its configuration file derives it."""
        return admittance_for_device(self.device) if self.device is not None else None


def excitation_for(params: ControllerParams) -> ExcitationParams:
    """The ramps' top: the configured peak assistance with a margin, within the force limit."""
    top = min(TOP_FORCE_MARGIN * params.amplitude_n, 0.6 * params.supervisor.force_limit_n)
    return ExcitationParams(top_force_n=max(top, 3.0 * FIT_LOW_FORCE_N))


def identify_session(
    bus: can.BusABC, params: ControllerParams, log: Callable[[str], None] = print
) -> tuple[IdentificationMaster | None, Identification]:
    """Boot the network on ``bus``, excite both legs, stop every node, estimate."""
    try:
        boot_network(bus, log)
    except BootError as exc:
        log(f"boot failed: {exc}")
        return None, Identification(f"boot: {exc}", {}, None, 0.0)
    excitation = excitation_for(params)
    core = IdentificationCore(params, excitation)
    master = IdentificationMaster(bus, core, plan.DriveScaling(), log=log)  # type: ignore[arg-type]
    master.run(lambda m: m.t >= IDENTIFY_MAX_S, max_seconds=IDENTIFY_MAX_S + 5.0)
    canopen.Network(bus).nmt.state = "STOPPED"
    fault = master.fault_reason or core.fault
    if fault is not None:
        return master, Identification(fault, {}, None, master.t)
    try:
        legs = {
            side: identify_leg(leg.rows, master.dt, FIT_LOW_FORCE_N, params.amplitude_n)
            for side, leg in core.legs.items()
        }
    except IdentificationError as exc:
        return master, Identification(f"identification: {exc}", {}, None, master.t)
    return master, Identification(None, legs, device_model(legs), master.t)


def device_model(legs: dict[str, LegIdentification]) -> DeviceModel:
    """One model for both legs (the controller's parameters are shared): the mean curve, the
    stiffest peak, the slowest loop, the longest delay (what sets B)."""
    fits = list(legs.values())
    n = len(fits)
    return DeviceModel(
        k_all_n_per_mm=sum(f.cable.k_all_n_per_mm for f in fits) / n,
        k_peak_n_per_mm=max(f.cable.k_peak_n_per_mm for f in fits),
        slack_mm=sum(f.cable.slack_mm for f in fits) / n,
        loop_delay_ms=max(f.drive.delay_ms for f in fits),
        drive_bandwidth_hz=min(f.drive.bandwidth_hz for f in fits),
        drive_damping=min(f.drive.damping for f in fits),
        phase_margin_deg=PHASE_MARGIN_DEG,
    )


def identified_params(params: ControllerParams, ident: Identification) -> ControllerParams:
    """``params`` with the identified device, ``K_all`` and ``B`` derived from it as loading
    its configuration file would (``firmware_py.config.stance_from_device``)."""
    assert ident.device is not None
    stance = stance_from_device(ident.device, params.stance, {})
    return dataclasses.replace(params, stance=stance, device=ident.device)


def identified_config_text(base: dict, ident: Identification, source: str) -> str:
    """A controller configuration: the base configuration's tables, less the stance keys the
    device determines, and the identified ``[device]`` table (``firmware_py.config`` derives
    ``K_all`` and ``B`` from it when the file is loaded)."""
    assert ident.device is not None
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    stance = data.get("stance", {})
    for key in DERIVED_FROM_DEVICE:
        stance.pop(key, None)
    if "stance" in data and not stance:
        del data["stance"]
    data["device"] = {
        k: round(v, 4) if isinstance(v, float) else v
        for k, v in dataclasses.asdict(ident.device).items()
    }
    header = (
        f"# Identified over the bus by `exo identify` from {source}, the wearer standing.\n"
        "# [device] is what was measured (firmware_py.core.identification); loading this file\n"
        "# derives [stance] k_all (the curve's line) and admittance_b (B for the phase margin\n"
        "# on k_peak, the loop's bandwidth and delay) from it.\n\n"
    )
    return header + dump_config(data)

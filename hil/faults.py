"""Faults the rig can inject at a moment of simulated time (``exo run --fault NAME[:ARG][@T]``).

Each fault is something a real rig can suffer, injected where it would arise: in a drive, in a
node's CAN controller, in a sensor. The controller is not told; what it does is measured from
its own log and the rig's truth (``jobs.fault_report``). The expected reaction of each is part
of its definition here, so a report can say whether it was met:

* ``go safe``: the controller detects the fault and brings both legs to the safe state (drives
  stopped and disabled, cable slack);
* ``hold slack``: nothing to detect on the bus, the cable must stay slack whatever the leg does;
* ``keep assisting``: a degradation the controller must ride through without a trip.

So far (issue 12 names more):

============================ ===========================================================
``drive-emcy[:SIDE]``        the drive reports a device fault (EMCY 0x2310, overcurrent)
                             and goes through Fault reaction active into Fault
``drive-heartbeat[:SIDE]``   the drive stops producing its heartbeat; its PDOs go on
``bus-off[:NODE]``           the node's CAN controller goes bus-off: it sends and takes
                             nothing; its device runs on (a drive's own heartbeat consumer
                             then faults it)
``loadcell-saturate[:SIDE]`` the load cell's channel reads its full scale
``loadcell-impossible[:SIDE]`` the channel reads -300 N, a push no cable can give
``imu-dropout[:SIDE]``       a fifth of the IMU node's frames never reach the bus
``imu-freeze[:SIDE]``        the IMU node's frames go on, all with its last values
============================ ===========================================================

SIDE is ``left`` (default) or ``right``; NODE a node of the plan (default ``drive_left``). T is
the onset in simulated seconds (default 10).
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_py.canbus import plan

DEFAULT_ONSET_S = 10.0
SIDES = ("left", "right")


@dataclass(frozen=True)
class FaultKind:
    description: str
    reaction: str  # "go safe" or "hold slack"
    argument: str  # "side" or "node"


FAULTS: dict[str, FaultKind] = {
    "drive-emcy": FaultKind(
        "the drive reports an overcurrent fault (EMCY 0x2310)", "go safe", "side"
    ),
    "drive-heartbeat": FaultKind("the drive stops its heartbeat", "go safe", "side"),
    "bus-off": FaultKind("the node's CAN controller goes bus-off", "go safe", "node"),
    "loadcell-saturate": FaultKind("the load cell's channel reads full scale", "go safe", "side"),
    "loadcell-impossible": FaultKind("the load cell's channel reads -300 N", "go safe", "side"),
    "imu-freeze": FaultKind("the IMU's frames repeat its last values", "go safe", "side"),
    "imu-dropout": FaultKind("a fifth of the IMU's frames are lost", "keep assisting", "side"),
}
IMU_DROPOUT_SHARE = 0.2
IMPOSSIBLE_FORCE_N = -300.0


class FaultSpecError(ValueError):
    """A ``--fault`` value that names no fault the rig can inject."""


@dataclass(frozen=True)
class FaultSpec:
    name: str
    target: str  # a side or a node name
    onset_s: float

    @property
    def kind(self) -> FaultKind:
        return FAULTS[self.name]

    @property
    def text(self) -> str:
        return f"{self.name}:{self.target}@{self.onset_s:g}"


def parse_fault(text: str) -> FaultSpec:
    """``NAME[:ARG][@T]`` -> a ``FaultSpec``; a clear error for anything else."""
    head, _, onset = text.partition("@")
    name, _, arg = head.partition(":")
    kind = FAULTS.get(name)
    if kind is None:
        raise FaultSpecError(f"unknown fault {name!r}: one of {', '.join(FAULTS)}")
    try:
        onset_s = float(onset) if onset else DEFAULT_ONSET_S
    except ValueError:
        raise FaultSpecError(f"fault {text!r}: the onset {onset!r} is not a number") from None
    if not onset_s >= 0.0:
        raise FaultSpecError(f"fault {text!r}: the onset must be at or after 0 s")
    if kind.argument == "side":
        target = arg or "left"
        if target not in SIDES:
            raise FaultSpecError(f"fault {text!r}: the side is left or right, not {target!r}")
    else:
        target = arg or "drive_left"
        if target not in {n.name for n in plan.SLAVES}:
            names = ", ".join(n.name for n in plan.SLAVES)
            raise FaultSpecError(f"fault {text!r}: no node {target!r} (one of {names})")
    return FaultSpec(name, target, onset_s)

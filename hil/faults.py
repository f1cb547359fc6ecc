"""Faults the rig can inject at a moment of simulated time (``exo run --fault NAME[:ARG][@T]``).

Each fault is something a real rig can suffer, injected where it would arise: in a drive, in a
node's CAN controller, in a sensor. The controller is not told; what it does is measured from
its own log and the rig's truth (``jobs.fault_report``). The expected reaction of each is part
of its definition here, so a report can say whether it was met:

* ``go safe``: the controller detects the fault and brings both legs to the safe state (drives
  stopped and disabled, cable slack);
* ``hold slack``: nothing to detect on the bus, the cable must stay slack whatever the leg does;
* ``keep assisting``: a degradation the controller must ride through without a trip.

=================================== ==========================================================
``drive-emcy[:SIDE]``               the drive reports a device fault (EMCY 0x2310, overcurrent)
                                    and goes through Fault reaction active into Fault
``drive-heartbeat[:SIDE]``          the drive stops producing its heartbeat; its PDOs go on
``drive-stall[:SIDE]``              the motor turns no more whatever its current (a jammed
                                    gear train), powered or not
``bus-off[:NODE]``                  the node's CAN controller goes bus-off: it sends and takes
                                    nothing; its device runs on (a drive's own heartbeat
                                    consumer then faults it)
``bus-loss[:RATE]``                 each frame, either way, lost with probability RATE (0.01)
``bus-burst[:MS]``                  nothing passes for MS ms (50): a loose connector
``bus-latency[:MS]``                the nodes' frames reach the bus MS ms late (5)
``pdo-corrupt[:NODE]``              the node's TPDOs go out one byte short (``loadcell``)
``babbling-node[:NODE]``            the node floods the bus with top-priority frames for ever
                                    (``imu_left``): nothing else wins arbitration
``loadcell-saturate[:SIDE]``        the load cell's channel reads its full scale
``loadcell-open[:SIDE]``            a broken bridge wire: the channel reads 0 N, noiseless
``loadcell-impossible[:SIDE]``      the channel reads -300 N, a push no cable can give
``imu-dropout[:SIDE]``              a fifth of the IMU node's frames never reach the bus
``imu-freeze[:SIDE]``               the IMU node's frames go on, all with its last values
``imu-drift[:SIDE]``                the shank IMU's angle drifts, 1 deg/s (a gyro bias the
                                    node's fusion lost track of)
``controller-kill``                 SIGKILL of the controller process (in one process: its
                                    session ends where it is, nothing more sent)
``stumble[:SIDE]``                  the swing foot is caught for 0.3 s, then the leg goes on
``stand-still``                     the person comes to a stand over a second (the belt runs on)
``walk-backward``                   the person walks backward (the gait time-reversed)
=================================== ==========================================================

SIDE is ``left`` (default) or ``right``; NODE a node of the plan; RATE a share in (0, 1]; MS a
duration in ms. T is the onset in simulated seconds (default 10).
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_py.canbus import plan

DEFAULT_ONSET_S = 10.0
SIDES = ("left", "right")


@dataclass(frozen=True)
class FaultKind:
    description: str
    reaction: str  # "go safe", "hold slack" or "keep assisting"
    argument: str  # "side", "node", "rate", "ms" or "" (none)
    default: str = ""  # the argument when none is given


FAULTS: dict[str, FaultKind] = {
    "drive-emcy": FaultKind(
        "the drive reports an overcurrent fault (EMCY 0x2310)", "go safe", "side", "left"
    ),
    "drive-heartbeat": FaultKind("the drive stops its heartbeat", "go safe", "side", "left"),
    "drive-stall": FaultKind("the motor is jammed", "go safe", "side", "left"),
    "bus-off": FaultKind("the node's CAN controller goes bus-off", "go safe", "node", "drive_left"),
    "bus-loss": FaultKind("frames are lost on the bus", "go safe", "rate", "0.01"),
    "bus-burst": FaultKind("nothing passes on the bus for a while", "go safe", "ms", "50"),
    "bus-latency": FaultKind("the nodes' frames reach the bus late", "go safe", "ms", "5"),
    "pdo-corrupt": FaultKind("the node's TPDOs are a byte short", "go safe", "node", "loadcell"),
    "babbling-node": FaultKind("a node floods the bus", "go safe", "node", "imu_left"),
    "loadcell-saturate": FaultKind(
        "the load cell's channel reads full scale", "go safe", "side", "left"
    ),
    "loadcell-open": FaultKind("the load cell's channel reads 0 N", "go safe", "side", "left"),
    "loadcell-impossible": FaultKind(
        "the load cell's channel reads -300 N", "go safe", "side", "left"
    ),
    "imu-freeze": FaultKind("the IMU's frames repeat its last values", "go safe", "side", "left"),
    "imu-dropout": FaultKind(
        "a fifth of the IMU's frames are lost", "keep assisting", "side", "left"
    ),
    "imu-drift": FaultKind("the shank angle drifts 1 deg/s", "keep assisting", "side", "left"),
    "controller-kill": FaultKind("the controller process is killed", "go safe", ""),
    "stumble": FaultKind("the swing foot is caught for 0.3 s", "hold slack", "side", "left"),
    "stand-still": FaultKind("the person stops and stands", "hold slack", ""),
    "walk-backward": FaultKind("the person walks backward", "hold slack", ""),
}
IMU_DROPOUT_SHARE = 0.2
IMPOSSIBLE_FORCE_N = -300.0
IMU_DRIFT_DEG_S = 1.0
STUMBLE_S = 0.3


class FaultSpecError(ValueError):
    """A ``--fault`` value that names no fault the rig can inject."""


@dataclass(frozen=True)
class FaultSpec:
    name: str
    target: str  # a side, a node name, a number (rate, ms), or "" for none
    onset_s: float

    @property
    def kind(self) -> FaultKind:
        return FAULTS[self.name]

    @property
    def value(self) -> float:
        """The argument as a number (``rate``: a share, ``ms``: seconds)."""
        number = float(self.target)
        return number / 1000.0 if self.kind.argument == "ms" else number

    @property
    def text(self) -> str:
        head = f"{self.name}:{self.target}" if self.target else self.name
        return f"{head}@{self.onset_s:g}"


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
    return FaultSpec(name, _argument(text, kind, arg or kind.default), onset_s)


def _argument(text: str, kind: FaultKind, arg: str) -> str:
    if kind.argument == "":
        if arg:
            raise FaultSpecError(f"fault {text!r} takes no argument")
        return ""
    if kind.argument == "side":
        if arg not in SIDES:
            raise FaultSpecError(f"fault {text!r}: the side is left or right, not {arg!r}")
        return arg
    if kind.argument == "node":
        if arg not in {n.name for n in plan.SLAVES}:
            names = ", ".join(n.name for n in plan.SLAVES)
            raise FaultSpecError(f"fault {text!r}: no node {arg!r} (one of {names})")
        return arg
    try:
        number = float(arg)
    except ValueError:
        raise FaultSpecError(f"fault {text!r}: {arg!r} is not a number") from None
    if kind.argument == "rate" and not 0.0 < number <= 1.0:
        raise FaultSpecError(f"fault {text!r}: the rate is a share in (0, 1], not {arg}")
    if kind.argument == "ms" and not 0.0 < number <= 60_000.0:
        raise FaultSpecError(f"fault {text!r}: the duration is 0 to 60000 ms, not {arg}")
    return f"{number:g}"

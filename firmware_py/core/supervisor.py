"""The leg supervisor's modes and its safety rules (Data File S2, child thread 3).

Start-up: pretension the cable to find the tendon baseline (Eq. 6's L1[t0] + L2[t0]), release it
to a slack position, let the user walk five silent strides, then assist. Throughout: forces
beyond the safe limit stop everything; the motor must not be, or be about to be, beyond its
position limits; the cable stays fully slack while silent or while the foot is static. Shutdown
releases the cable to its initial position and zeroes the speed.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from firmware_py.core.bounds import clamp
from firmware_py.params import SupervisorParams


class Mode(enum.Enum):
    PRETENSION = "pretension"  # wind in slowly until the pretension force: baseline x0
    RELEASE = "release"  # pay out to the slack position
    SILENT = "silent"  # cable fully slack for the first strides (transparent walking)
    ASSIST = "assist"  # stance force tracking / swing quasi-slack
    SHUTDOWN = "shutdown"  # back to the initial position
    DONE = "done"  # at the initial position, zero speed
    FAULT = "fault"  # zero speed, drive disabled: the cable goes slack


# The modes as module constants too, for the 1 kHz path. On CPython 3.11 a member read from
# its class (``Mode.ASSIST``) goes through the hook of ``EnumType.__getattr__``: 65 ns, where
# a module constant takes 2 (3.12 dropped the hook). The control loop and the emulators read
# some 40 members a millisecond: 6 % of a lock-step cycle (counted), so they use these.
PRETENSION = Mode.PRETENSION
RELEASE = Mode.RELEASE
SILENT = Mode.SILENT
ASSIST = Mode.ASSIST
SHUTDOWN = Mode.SHUTDOWN
DONE = Mode.DONE
FAULT = Mode.FAULT


#: Modes in which the drive is held enabled. A tuple: ``in`` tests identity first, where a set
#: would call ``Enum.__hash__``, a Python function, every millisecond.
ENABLED_MODES = (Mode.PRETENSION, Mode.RELEASE, Mode.SILENT, Mode.ASSIST, Mode.SHUTDOWN)


@dataclass(frozen=True, slots=True)
class Fault:
    """Why a leg (and with it the whole exoskeleton) went to its safe state."""

    source: str  # e.g. "left leg", or a node name from the bus shell
    reason: str
    t: float

    def __str__(self) -> str:
        return f"{self.source}: {self.reason} (t = {self.t:.3f} s)"


#: a cable under this force counts as slack for the moves that release it
RELEASED_FORCE_N = 5.0
#: the slack the moves that release the cable keep from the tendon model's taut point (Eq. 6):
#: a few degrees of ankle (the IMUs' prediction error) at r = 100 mm
RELEASE_MARGIN_MM = 5.0
#: how far ahead a slack move looks at the ankle's motion, s (about the motor's time to reach
#: full speed against its reflected mass)
SLACK_LOOKAHEAD_S = 0.02


def slack_move(
    params: SupervisorParams,
    target: float,
    retraction: float,
    taut_mm: float,
    taut_rate: float,
    force: float,
    unload_gain: float = 0.0,
) -> float:
    """A move to ``target`` (release, shutdown) that keeps the cable slack whatever the leg
    does: never closer than ``RELEASE_MARGIN_MM`` to where Eq. 6 puts the taut cable now, and,
    while the cable is within that margin or still pulls, paying out at least as fast as the
    ankle's motion takes the taut point away (``-r dtheta_DF/dt``; the ankle dorsiflexes at up
    to 300 deg/s, 500 mm/s of cable, against the move's 60 mm/s). A cable that still pulls is
    also paid out at ``unload_gain`` (mm/s per N above the released force: the stance loop's
    1/B, Eq. 10), since a still ankle moves no taut point and the 60 mm/s alone took 25 ms to
    unload 19 N. A slack cable far from taut is left to the proportional move (no drift)."""
    # the taut point where the ankle will have taken it within the look-ahead: in running
    # it moves 5 mm in 7 ms, faster than the motor reverses
    # (comparisons, not min(): see core.bounds; the same results, NaN included)
    receding = taut_rate if taut_rate < 0.0 else 0.0  # min(0.0, taut_rate)
    limit = taut_mm + receding * SLACK_LOOKAHEAD_S - RELEASE_MARGIN_MM
    move = position_move(params, limit if limit < target else target, retraction)
    if retraction > limit or force > RELEASED_FORCE_N:
        move += receding
    if force > RELEASED_FORCE_N:
        move -= unload_gain * (force - RELEASED_FORCE_N)
    return move


def fault_release_target(
    params: SupervisorParams, retraction: float, forces: tuple[float, ...], k_all: float
) -> float | None:
    """Where a fault's release stops paying out: the stretch of the largest plausible force
    (Eq. 6's ``F / K_all``) and the release margin below the retraction at the trip; None
    where no candidate says the cable pulls (a slack cable needs no release: the drive is
    disabled at once).

    ``forces`` are the candidates: the load cell's, the desired one, the tendon model's. A
    reading outside ``[0, force_limit_n]`` is taken for a failed sensor and left out (a
    saturated channel would send the cable all the way out), and none counts above the limit.
    """
    plausible = [f for f in forces if 0.0 <= f <= params.force_limit_n]
    largest = max(plausible, default=0.0)
    if largest < RELEASED_FORCE_N:
        return None
    return retraction - largest / k_all - RELEASE_MARGIN_MM


def check_limits(
    params: SupervisorParams, home: float, retraction: float, force: float
) -> str | None:
    """A safety limit the measurements break, or None."""
    if force > params.force_limit_n:
        return f"cable force {force:.1f} N above the limit {params.force_limit_n:.1f} N"
    if force < params.min_force_n:
        return f"cable force {force:.1f} N: a cable cannot push (the load cell has failed)"
    lo, hi = home + params.min_position_mm, home + params.max_position_mm
    if not lo <= retraction <= hi:
        return (
            f"motor position {retraction - home:.1f} mm outside [{params.min_position_mm}, "
            f"{params.max_position_mm}] mm"
        )
    return None


def limit_speed(params: SupervisorParams, home: float, retraction: float, speed: float) -> float:
    """Saturate a speed command and cut it so it cannot cross a position limit within the
    look-ahead horizon ("aren't or will be not beyond safe limits")."""
    speed = clamp(speed, -params.max_speed_mm_s, params.max_speed_mm_s)
    h = params.limit_horizon_s
    hi = home + params.max_position_mm
    lo = home + params.min_position_mm
    if retraction + speed * h > hi:
        speed = max(0.0, (hi - retraction) / h) if speed > 0 else speed
    if retraction + speed * h < lo:
        speed = min(0.0, (lo - retraction) / h) if speed < 0 else speed
    return speed


def position_move(params: SupervisorParams, target: float, retraction: float) -> float:
    """Speed command of a bounded proportional move to ``target`` (release, hold, shutdown)."""
    speed = params.position_gain * (target - retraction)
    v_max = params.position_speed_mm_s
    return clamp(speed, -v_max, v_max)

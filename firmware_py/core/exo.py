"""Both legs: two independent leg controllers under one safety rule.

Each leg has its own tracker, profile, tendon model and controllers; nothing is shared but the
parameters. A fault on either leg, or one reported by the shell (a lost node, an EMCY), takes
both legs to the safe state: "ensure forces aren't beyond safe limits, otherwise reset all child
thread flags" (Data File S2, thread 3 line 5).
"""

from __future__ import annotations

from firmware_py.core.angles import LegKinematics
from firmware_py.core.gait_events import GaitEvent
from firmware_py.core.leg import DriveFeedback, LegCommand, LegController
from firmware_py.core.supervisor import DONE, FAULT, Fault
from firmware_py.params import ControllerParams

SIDES = ("left", "right")


class ExoController:
    """The bilateral controller, stepped by a shell at the control rate."""

    def __init__(self, params: ControllerParams | None = None) -> None:
        self.params = params or ControllerParams()
        self.legs = {side: LegController(self.params, side) for side in SIDES}

    def on_imu(self, side: str, kin: LegKinematics) -> GaitEvent | None:
        return self.legs[side].on_imu(kin)

    def step(self, t: float, feedback: dict[str, DriveFeedback]) -> dict[str, LegCommand]:
        """One control period for both legs; a fault on one stops the other in the same period."""
        commands = self._step_legs(t, feedback)
        if self.legs["left"].fault is None and self.legs["right"].fault is None:
            return commands
        fault = self.fault
        if fault is not None and any(leg.mode is not FAULT for leg in self.legs.values()):
            self.trip(f"{fault.source}: {fault.reason}", t, source="exoskeleton")
            commands = self._step_legs(t, feedback)
        return commands

    def _step_legs(self, t: float, feedback: dict[str, DriveFeedback]) -> dict[str, LegCommand]:
        # both legs by name, not a comprehension: on CPython 3.11 one is a function call of its
        # own, with its frame, every millisecond
        left, right = self.legs["left"], self.legs["right"]
        return {"left": left.step(t, feedback["left"]), "right": right.step(t, feedback["right"])}

    @property
    def fault(self) -> Fault | None:
        """The first fault of either leg, if any."""
        faults = [leg.fault for leg in self.legs.values() if leg.fault is not None]
        return min(faults, key=lambda f: f.t) if faults else None

    def trip(self, reason: str, t: float, source: str, frozen: tuple[str, ...] = ()) -> None:
        """Both legs to the safe state; the drives of ``frozen`` sides (a drive that is
        itself the fault) are disabled at once, the others release their cable first."""
        for side, leg in self.legs.items():
            leg.trip(reason, t, source, release=side not in frozen)

    def request_shutdown(self) -> None:
        for leg in self.legs.values():
            leg.request_shutdown()

    @property
    def done(self) -> bool:
        ended = (DONE, FAULT)
        return self.legs["left"].mode in ended and self.legs["right"].mode in ended

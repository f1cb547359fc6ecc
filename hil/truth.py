"""The rig's ground truth, one row per control period: what no sensor on the bus reports.

Per leg: the emulated biological ankle moment, the true shank and ankle angles, the cable force
at the heel and what the load cell digitised, the motor's retraction and the suit's migration;
the belt speed. ``arrays`` adds the force-plate events (heel strikes, foot-offs) and the belt
perturbations, as ``hil.npz`` stores them and ``jobs.metrics`` reads them.
"""

from __future__ import annotations

import numpy as np

from hil.rig import SIDES, LegWorld, Rig

LEG_SIGNALS = (
    "moment",
    "shank",
    "dorsiflexion",
    "force",
    "load_cell",
    "retraction",
    "migration",
    "powered",
)


COLUMNS = ("t", "belt_speed", *(f"{side}_{name}" for side in SIDES for name in LEG_SIGNALS))


def _leg_row(leg: LegWorld) -> tuple[float, ...]:
    """One leg's values, in the order of ``LEG_SIGNALS``."""
    kin, cable = leg.kin, leg.cable
    return (
        kin.ankle_moment,
        kin.shank_angle,
        kin.dorsiflexion,
        cable.force_n,
        leg.last_reading,
        leg.motor.retraction_mm,
        cable.migration_mm,
        1.0 if leg.powered else 0.0,
    )


class TruthRecorder:
    """One row per control period, kept as a tuple (one append per period, not one per
    value); ``arrays`` turns the rows into columns once, at the end."""

    def __init__(self) -> None:
        self.rows: list[tuple[float, ...]] = []

    def record(self, rig: Rig, t: float) -> None:
        legs = rig.legs
        self.rows.append(
            (t, rig.treadmill.speed, *_leg_row(legs["left"]), *_leg_row(legs["right"]))
        )

    def column(self, name: str) -> np.ndarray:
        return self._table()[:, COLUMNS.index(name)]

    def _table(self) -> np.ndarray:
        return np.asarray(self.rows, dtype=float).reshape(-1, len(COLUMNS))

    def arrays(self, rig: Rig) -> dict[str, np.ndarray]:
        table = self._table()
        arrays = {name: table[:, i].copy() for i, name in enumerate(COLUMNS)}
        for side in SIDES:
            leg = rig.legs[side]
            arrays[f"{side}_heel_strikes"] = leg.heel_strikes
            arrays[f"{side}_foot_offs"] = leg.foot_offs
        events = rig.treadmill.events  # belt perturbations: (t, kind, stride)
        arrays["perturbation_t"] = np.asarray([e[0] for e in events], dtype=float)
        arrays["perturbation_kind"] = np.asarray([e[1] for e in events], dtype=str)
        return arrays

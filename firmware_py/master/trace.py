"""The controller's per-cycle record: what ``controller.npz`` stores for the run's metrics and
plots, one row per control period and leg."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from firmware_py.core.exo import SIDES, ExoController
from firmware_py.core.leg import DriveFeedback, LegCommand
from firmware_py.core.supervisor import ASSIST, FAULT

SIGNALS = (
    "f_des",
    "force",
    "shank",
    "stance",
    "assisting",
    "v_fb",
    "v_ff",
    "velocity",
    "retraction",
    "fault",
)


FLAGS = frozenset({"stance", "assisting", "fault"})  # stored as booleans
COLUMNS = ("t", *(f"{side}_{name}" for side in SIDES for name in SIGNALS))


@dataclass
class CycleTrace:
    """One row per control period, kept as a tuple (one append per period, not one per
    value); ``arrays`` turns the rows into columns once, at the end."""

    rows: list[tuple] = field(default_factory=list)

    def record(
        self,
        t: float,
        exo: ExoController,
        feedback: dict[str, DriveFeedback],
        commands: dict[str, LegCommand],
    ) -> None:
        row: list = [t]
        for side in SIDES:
            c, fb, leg = commands[side], feedback[side], exo.legs[side]
            row += (
                c.f_des,
                fb.force_n,
                leg.shank_predictor.angle if leg.tracker.latest else 0.0,
                c.in_stance,
                c.mode is ASSIST,
                c.v_fb,
                c.v_ff,
                c.velocity_mm_s,
                fb.retraction_mm,
                c.mode is FAULT,
            )
        self.rows.append(tuple(row))

    def arrays(self) -> dict[str, np.ndarray]:
        table = np.asarray(self.rows, dtype=float).reshape(-1, len(COLUMNS))
        out = {}
        for i, name in enumerate(COLUMNS):
            column = table[:, i].copy()
            out[name] = column.astype(bool) if name.partition("_")[2] in FLAGS else column
        return out

"""A jammed drive: told to move, its position does not change by a single count.

The drives report their position only (``DRIVE_FB``: 0x6064 and the statusword), so a jam is
seen where the command and the position disagree. A motor that moves changes its position
every millisecond: at the rig's scaling a count is well under a micrometre, and even a
reversal passes through zero speed in one period or two. The command reaches the motor a few
periods late (the next SYNC, the drive's pipeline, its ramp), so a jam is only declared once
the position has stood still, to the count, for ``STILL_PERIODS`` periods in a row while every
command of those periods asked for ``MIN_SPEED_MM_S`` or more.

Not in the paper (its drives are trusted); a supervision of this project (issue 12).
"""

from __future__ import annotations

STILL_PERIODS = 8  # 8 ms: detection within 10 ms of the first command the jam refuses
MIN_SPEED_MM_S = 50.0


class StallMonitor:
    """One drive's jam check, stepped every control period."""

    def __init__(
        self, still_periods: int = STILL_PERIODS, min_speed_mm_s: float = MIN_SPEED_MM_S
    ) -> None:
        self.still_periods = still_periods
        self.min_speed_mm_s = min_speed_mm_s
        self._last_position: float | None = None
        self._last_command = 0.0
        self._still = 0

    def step(self, position_mm: float, command_mm_s: float) -> bool:
        """This period's reported position and the command sent now; True: jammed."""
        refused = (
            position_mm == self._last_position and abs(self._last_command) >= self.min_speed_mm_s
        )
        self._still = self._still + 1 if refused else 0
        self._last_position = position_mm
        self._last_command = command_mm_s
        return self._still >= self.still_periods

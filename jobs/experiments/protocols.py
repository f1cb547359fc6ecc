"""The paper's protocols and the figures it reports, in one place for every study.

Session 1 (tracking at constant speed): LW 1.33 m/s, LR 2.20 m/s, RA 1.33 m/s at +10 deg, RD
1.33 m/s at -10 deg, 15 % of body weight, two minutes each. Its figures: tracking RMSE (mean
+- SD over ten assisted cycles after settling, % of the peak desired force) and the parameters
settling after 9-11 cycles.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Activity:
    speed: float  # m/s, the treadmill's
    slope_deg: float  # the treadmill's incline


SESSION1 = {
    "LW": Activity(1.33, 0.0),
    "LR": Activity(2.20, 0.0),
    "RA": Activity(1.33, 10.0),
    "RD": Activity(1.33, -10.0),
}
SESSION1_ASSIST = 0.15
SESSION1_DURATION_S = 120.0  # two minutes of each activity
SCORED_CYCLES = 10  # ten assisted cycles after settling

#: session 1's RMSE, % of the peak desired force (mean, SD)
PAPER_RMSE = {"LW": (2.80, 0.27), "LR": (7.87, 0.67), "RA": (4.00, 0.47), "RD": (5.27, 0.27)}
PAPER_SETTLE_CYCLES = (9, 11)
#: what every experiment report says of session 3
SESSION3_NOTE = (
    "Session 3 (metabolic cost and muscle activity with and without assistance) needs people: "
    "the rig does not emulate a wearer's physiology, so no figure of it is reported here."
)
#: session 2's Pearson r of the shank-angle profile against the biological moment (mean)
PAPER_R = 0.92


def session1_speed(activity: str) -> float:
    """The paper's session-1 speed for an activity (``exo run --activity A`` without
    ``--speed``)."""
    return SESSION1[activity].speed

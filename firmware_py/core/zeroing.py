"""The zeros taken while the user stands still before pretension: IMUs and load cells.

Data File S2 line 2 calibrates the IMUs standing straight: the mean pitch of each sensor over the
first ``samples`` IMU samples is the zero of its segment (``firmware_py.core.angles``). Over the
same time the cables hang slack, so the mean load-cell reading is the cell's zero offset (the
tare). The controller core is stepped only once both legs are calibrated; every shell that runs
it (the CANopen master, the in-process loop) takes its zeros here.
"""

from __future__ import annotations

from firmware_py.core.angles import LegImuCalibration, calibrate_standing

CALIBRATION_SAMPLES = 50  # 0.5 s of standing at 100 Hz


class StandingZeroing:
    """Collects the standing samples of both legs; ``ValueError`` on a leg that moved."""

    def __init__(self, signs: dict[str, float], samples: int = CALIBRATION_SAMPLES) -> None:
        if samples < 1:
            raise ValueError("the standing calibration needs at least one sample")
        self.signs = signs
        self.samples = samples
        self.calibrations: dict[str, LegImuCalibration] = {}
        self.tare: dict[str, float] = {side: 0.0 for side in signs}
        self.tared = False  # the tare is taken (at the first reading after the calibration)
        self.calibrated = False  # every leg's IMUs are calibrated (read twice a millisecond)
        self._pitches: dict[str, list[tuple[float, float]]] = {side: [] for side in signs}
        self._forces: dict[str, list[float]] = {side: [] for side in signs}

    def imu(self, side: str, shank_pitch: float, foot_pitch: float) -> LegImuCalibration | None:
        """One raw IMU sample of a leg not yet calibrated; its calibration once complete."""
        pitches = self._pitches[side]
        pitches.append((shank_pitch, foot_pitch))
        if len(pitches) < self.samples:
            return None
        sign = self.signs[side]
        shank = calibrate_standing([s for s, _ in pitches], sign)
        foot = calibrate_standing([f for _, f in pitches], sign)
        self.calibrations[side] = LegImuCalibration(shank, foot)
        self.calibrated = len(self.calibrations) == len(self.signs)
        return self.calibrations[side]

    def forces(self, raw: dict[str, float]) -> dict[str, float]:
        """Load-cell readings less their zero: samples are the tare until both legs are
        calibrated, whose mean is then subtracted from every reading."""
        if not self.calibrated:
            for side, value in raw.items():
                self._forces[side].append(value)
        elif not self.tared:
            for side, values in self._forces.items():
                self.tare[side] = sum(values) / len(values) if values else 0.0
                values.clear()
            self.tared = True
        tare = self.tare
        zeroed = {}  # a loop, not a comprehension: on CPython 3.11 that is a call of its own
        for side, value in raw.items():
            zeroed[side] = value - tare[side]
        return zeroed

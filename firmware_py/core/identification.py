"""Identification of the suit and drive, as a lab does it before anyone walks in the suit.

With the wearer standing still, each leg's drive runs a short excitation (``CableExcitation``,
stepped at the control rate like any control law) and the recorded encoder position, speed
and load-cell force give (``identify_leg``):

* **the force-displacement curve**: slow loading and unloading ramps between a few newtons
  and the top force (the configured peak assistance and a margin). Averaging the loading and
  unloading branches at equal force cancels what reverses with the direction of motion (the
  sheath's friction band, the lost motion, the suit's hysteresis), so what is left is the
  suit's curve. Its least-squares line over the working range is Eq. 6's ``K_all`` (as Fig. S3
  fits its 12.5 N/mm); the slope over the top fifth of the range is the stiffest the force loop
  will meet (``k_peak``); the line's intercept, against the position where force first
  appeared, is the slack that the suit's fabric takes up before it carries load;
* **the drive's velocity loop**: with the cable released, speed steps and a chirp. A
  second-order loop (natural frequency, damping) behind a delay is fitted to the measured
  speed; the delay is reported from the command's SYNC to the encoder's answer, and the
  bandwidth as the fitted loop's -3 dB point.

``B`` of Eq. 10 then follows from the phase-margin rule (``firmware_py.core.stance``) on the
stiffest ``k_peak`` and the slowest loop. Everything here is pure: the master's shell
(``firmware_py.master.identify``) feeds it the bus's samples.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from firmware_py.core.leg import DriveFeedback
from firmware_py.core.stance import admittance_for_phase_margin
from firmware_py.core.supervisor import check_limits, position_move
from firmware_py.params import DeviceModel, SupervisorParams

PHASE_MARGIN_DEG = 60.0
ONSET_FORCE_N = 1.0  # the cable "carries force" from here (3 load-cell noise deviations)
HOLD_S = 0.0005  # the zero-order hold of a 1 ms command: half a period of delay


class Phase(enum.Enum):
    SETTLE = "settle"  # hold still: the standing calibration and the tare
    TAKE_UP = "take-up"  # wind in until the cable carries the engagement force
    LOAD = "load"  # slow ramp up to the top force
    UNLOAD = "unload"  # slow ramp down to the unload force
    RELEASE = "release"  # pay out, the cable slack
    VELOCITY = "velocity"  # speed steps and a chirp on the free motor
    DONE = "done"
    FAULT = "fault"


PHASE_CODES = {p: i for i, p in enumerate(Phase)}


@dataclass(frozen=True, slots=True)
class ExcitationParams:
    top_force_n: float = 120.0  # the ramps' top (set from the configured assistance)
    engage_force_n: float = 4.0
    unload_force_n: float = 2.0
    takeup_speed_mm_s: float = 10.0
    ramp_speed_mm_s: float = 10.0  # quasi-static: the drive's lag is a hundredth of a mm
    ramp_cycles: int = 2
    release_mm: float = 15.0  # below where the cable engaged
    settle_s: float = 0.8
    step_speeds_mm_s: tuple[float, ...] = (20.0, -20.0, 40.0, -40.0, 0.0)
    step_s: float = 0.15
    chirp_amplitude_mm_s: float = 15.0
    chirp_hz: tuple[float, float] = (1.0, 30.0)
    chirp_s: float = 3.0
    max_takeup_mm: float = 80.0


@dataclass
class CableExcitation:
    """One leg's excitation program: a velocity command per control period."""

    params: ExcitationParams
    limits: SupervisorParams
    phase: Phase = Phase.SETTLE
    fault: str | None = None
    #: one row per period: (t, phase code, x mm, speed mm/s, force N, command mm/s)
    rows: list[tuple[float, int, float, float, float, float]] = field(default_factory=list)
    _since: float = 0.0  # when the phase began (the first step's time until SETTLE ends)
    _home: float | None = None
    _engaged_mm: float = 0.0
    _cycles_done: int = 0
    _start_mm: float = 0.0

    def step(self, t: float, fb: DriveFeedback) -> float:
        if self._home is None:
            self._home = fb.retraction_mm
            self._since = t
        if self.phase not in (Phase.DONE, Phase.FAULT):
            problem = check_limits(self.limits, self._home, fb.retraction_mm, fb.force_n)
            if problem is None and fb.force_n > 1.5 * self.params.top_force_n:
                problem = f"force {fb.force_n:.1f} N beyond the excitation's top"
            if problem is not None:
                self.fault = problem
                self.phase = Phase.FAULT
        command = self._command(t, fb)
        self.rows.append(
            (
                t,
                PHASE_CODES[self.phase],
                fb.retraction_mm,
                fb.retraction_rate_mm_s,
                fb.force_n,
                command,
            )
        )
        return command

    def _enter(self, phase: Phase, t: float) -> None:
        self.phase = phase
        self._since = t

    def _command(self, t: float, fb: DriveFeedback) -> float:
        p, phase = self.params, self.phase
        elapsed = t - self._since
        if phase is Phase.SETTLE:
            if elapsed >= p.settle_s:
                self._enter(Phase.TAKE_UP, t)
                self._start_mm = fb.retraction_mm
            return 0.0
        if phase is Phase.TAKE_UP:
            if fb.force_n >= p.engage_force_n:
                self._engaged_mm = fb.retraction_mm
                self._enter(Phase.LOAD, t)
            elif fb.retraction_mm - self._start_mm > p.max_takeup_mm:
                self.fault = f"no force after {p.max_takeup_mm:.0f} mm of take-up"
                self._enter(Phase.FAULT, t)
                return 0.0
            return p.takeup_speed_mm_s
        if phase is Phase.LOAD:
            if fb.force_n >= p.top_force_n:
                self._enter(Phase.UNLOAD, t)
                return -p.ramp_speed_mm_s
            return p.ramp_speed_mm_s
        if phase is Phase.UNLOAD:
            if fb.force_n <= p.unload_force_n:
                self._cycles_done += 1
                self._enter(Phase.LOAD if self._cycles_done < p.ramp_cycles else Phase.RELEASE, t)
                return 0.0
            return -p.ramp_speed_mm_s
        if phase is Phase.RELEASE:
            target = self._engaged_mm - p.release_mm
            if abs(fb.retraction_mm - target) < self.limits.position_tolerance_mm:
                self._enter(Phase.VELOCITY, t)
                return 0.0
            return position_move(self.limits, target, fb.retraction_mm)
        if phase is Phase.VELOCITY:
            command = self._velocity_program(elapsed)
            if command is None:
                self._enter(Phase.DONE, t)
                return 0.0
            return command
        return 0.0  # DONE, FAULT

    def _velocity_program(self, elapsed: float) -> float | None:
        """Speed steps, then a linear chirp; None once over."""
        p = self.params
        steps = len(p.step_speeds_mm_s)
        if elapsed < steps * p.step_s:
            return p.step_speeds_mm_s[int(elapsed / p.step_s)]
        tau = elapsed - steps * p.step_s
        if tau >= p.chirp_s:
            return None
        f0, f1 = p.chirp_hz
        phase = 2.0 * math.pi * (f0 * tau + 0.5 * (f1 - f0) / p.chirp_s * tau * tau)
        return p.chirp_amplitude_mm_s * math.sin(phase)

    @property
    def done(self) -> bool:
        return self.phase in (Phase.DONE, Phase.FAULT)


# -- estimation -------------------------------------------------------------------------------
class IdentificationError(ValueError):
    """The recorded excitation does not determine the device (too few samples, no load)."""


@dataclass(frozen=True, slots=True)
class CableFit:
    k_all_n_per_mm: float  # least-squares line over the working range (Eq. 6's K_all)
    k_peak_n_per_mm: float  # slope over the top fifth of the range
    slack_mm: float  # from the first force (ONSET_FORCE_N) to the line's zero-force intercept
    fit_r2: float
    force_range_n: tuple[float, float]


@dataclass(frozen=True, slots=True)
class DriveFit:
    delay_ms: float  # from the command's SYNC to the encoder's answer
    natural_frequency_hz: float
    damping: float
    bandwidth_hz: float  # -3 dB of the fitted loop
    rms_error_mm_s: float


def second_order_bandwidth(natural_hz: float, damping: float) -> float:
    """-3 dB frequency of ``w_n^2 / (s^2 + 2 zeta w_n s + w_n^2)``."""
    z2 = damping * damping
    return natural_hz * math.sqrt(1.0 - 2.0 * z2 + math.sqrt(4.0 * z2 * z2 - 4.0 * z2 + 2.0))


def _branch(rows: np.ndarray, code: int) -> list[np.ndarray]:
    """The runs of consecutive rows in one phase."""
    inside = rows[:, 1] == code
    edges = np.flatnonzero(np.diff(np.concatenate(([0], inside.astype(int), [0]))))
    return [rows[a:b] for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _position_at_forces(branch: np.ndarray, forces: np.ndarray) -> np.ndarray:
    """x at each force along a ramp. The force is noisy, so it is first made monotonic in time
    (its running maximum on a loading ramp, its running minimum on an unloading one)."""
    x, f = branch[:, 2], branch[:, 4]
    if f[-1] >= f[0]:
        return np.interp(forces, np.maximum.accumulate(f), x)
    return np.interp(forces, np.minimum.accumulate(f)[::-1], x[::-1])


def fit_cable(rows: np.ndarray, low_n: float, high_n: float) -> CableFit:
    """The suit's curve from the LOAD and UNLOAD ramps (see the module docstring)."""
    loads = _branch(rows, PHASE_CODES[Phase.LOAD])
    unloads = _branch(rows, PHASE_CODES[Phase.UNLOAD])
    if not loads or not unloads or len(loads[0]) < 20:
        raise IdentificationError("no loading and unloading ramps recorded")
    top = min(b[:, 4].max() for b in loads)
    high_n = min(high_n, 0.95 * top)
    if high_n <= low_n:
        raise IdentificationError(f"the ramps reached {top:.1f} N only")
    forces = np.linspace(low_n, high_n, 60)
    ups = [_position_at_forces(b, forces) for b in loads]
    downs = [_position_at_forces(b, forces) for b in unloads]
    x = 0.5 * (np.mean(ups, axis=0) + np.mean(downs, axis=0))
    slope, intercept = np.polyfit(x, forces, 1)  # F = K x + c
    residual = forces - (slope * x + intercept)
    r2 = 1.0 - float(np.sum(residual**2) / np.sum((forces - forces.mean()) ** 2))
    top_fifth = forces >= low_n + 0.8 * (high_n - low_n)
    k_peak = float(np.polyfit(x[top_fifth], forces[top_fifth], 1)[0])
    # the first force on the first loading ramp, against where the line says zero
    first = loads[0]
    onset = first[np.argmax(first[:, 4] > ONSET_FORCE_N), 2]
    down = _position_at_forces(unloads[0], np.array([ONSET_FORCE_N]))[0]
    up_onset = 0.5 * (onset + down)
    slack = max(0.0, -intercept / slope - up_onset)
    return CableFit(float(slope), k_peak, float(slack), r2, (low_n, float(high_n)))


def _loop_response(command: np.ndarray, w: float, zeta: float, dt: float) -> np.ndarray:
    """Mean speed over each period of the discretised second-order loop driven by
    ``command`` (the encoder's speed: a position difference over one period)."""
    a = np.array([[0.0, 1.0], [-w * w, -2.0 * zeta * w]])
    phi = np.eye(2)
    term = np.eye(2)
    for k in range(1, 30):
        term = term @ a * (dt / k)
        phi = phi + term
    f_vv, f_va, f_av, f_aa = phi[0, 0], phi[0, 1], phi[1, 0], phi[1, 1]
    g_v, g_a = 1.0 - f_vv, -f_av
    v = acc = 0.0
    out = np.empty(len(command))
    for i, r in enumerate(command.tolist()):
        v_new = f_vv * v + f_va * acc + g_v * r
        acc = f_av * v + f_aa * acc + g_a * r
        out[i] = 0.5 * (v + v_new)
        v = v_new
    return out


def fit_drive(rows: np.ndarray, dt: float, max_delay_ms: int = 12) -> DriveFit:
    """The velocity loop from the VELOCITY phase (see the module docstring)."""
    segments = _branch(rows, PHASE_CODES[Phase.VELOCITY])
    if not segments or len(segments[0]) < 200:
        raise IdentificationError("no velocity excitation recorded")
    seg = segments[0]
    command, measured = seg[:, 5], seg[:, 3]
    # row k holds the speed measured over the period after command k-1 was sent
    command, measured = command[:-1], measured[1:]

    def error(w_hz: float, zeta: float) -> tuple[float, int]:
        """The mean squared error at the best whole-period delay, and that delay."""
        model = _loop_response(command, 2.0 * math.pi * w_hz, zeta, dt)
        errors = [
            float(np.mean((measured[max_delay_ms:] - _shifted(model, d)[max_delay_ms:]) ** 2))
            for d in range(max_delay_ms + 1)
        ]
        d = int(np.argmin(errors))
        return errors[d], d

    def fit(w_hz: float, zeta: float) -> tuple[float, int, float, float]:
        return (*error(w_hz, zeta), w_hz, zeta)  # (error, delay periods, frequency, damping)

    best = min(
        (
            fit(float(w), z)
            for w in np.geomspace(5.0, 120.0, 20)
            for z in (0.4, 0.55, 0.7, 0.85, 1.0, 1.2)
        ),
        key=lambda f: f[0],
    )
    # refine: coordinate steps of shrinking size around the best grid point
    step_w, step_z = 0.15, 0.1
    for _ in range(12):
        improved = False
        for dw, dz in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            _, _, w_hz, zeta = best  # each step from the best point so far
            trial = fit(w_hz * math.exp(dw * step_w), min(2.0, max(0.2, zeta + dz * step_z)))
            if trial[0] < best[0]:
                best, improved = trial, True
        if not improved:
            step_w, step_z = step_w / 2.0, step_z / 2.0
    squared_error, d, w_hz, zeta = best
    # the fractional delay: the two neighbouring shifts, blended
    model = _loop_response(command, 2.0 * math.pi * w_hz, zeta, dt)
    fraction = _fractional_shift(model, measured, d, max_delay_ms)
    delay_ms = d + fraction + 1.0  # + the period from the command's SYNC to the next
    return DriveFit(
        delay_ms=delay_ms,
        natural_frequency_hz=w_hz,
        damping=zeta,
        bandwidth_hz=second_order_bandwidth(w_hz, zeta),
        rms_error_mm_s=math.sqrt(squared_error),
    )


def _shifted(model: np.ndarray, periods: int) -> np.ndarray:
    """The model's output delayed by whole periods (zeros before it starts)."""
    periods = max(0, periods)
    return np.concatenate((np.zeros(periods), model[: len(model) - periods]))


def _fractional_shift(model: np.ndarray, measured: np.ndarray, d: int, skip: int) -> float:
    """The fraction of a period, -0.5..0.5, that best aligns the model shifted by ``d``."""
    target = measured[skip:]
    best_fraction, best_error = 0.0, math.inf
    for fraction in np.linspace(-0.5, 0.5, 21):
        lo, hi = (d - 1, d) if fraction < 0 else (d, d + 1)
        u = fraction + 1.0 if fraction < 0 else fraction
        blend = (1.0 - u) * _shifted(model, lo)[skip:] + u * _shifted(model, hi)[skip:]
        e = float(np.mean((target - blend) ** 2))
        if e < best_error:
            best_fraction, best_error = float(fraction), e
    return best_fraction


@dataclass(frozen=True, slots=True)
class LegIdentification:
    cable: CableFit
    drive: DriveFit


def identify_leg(
    rows: list[tuple[float, int, float, float, float, float]],
    dt: float,
    low_n: float,
    high_n: float,
) -> LegIdentification:
    table = np.asarray(rows, dtype=float)
    if table.ndim != 2 or len(table) < 100:
        raise IdentificationError("too few samples")
    return LegIdentification(fit_cable(table, low_n, high_n), fit_drive(table, dt))


def admittance_for_device(device: DeviceModel) -> float:
    """Eq. 10's B for an identified device: the phase-margin rule on its stiffest slope, its
    loop's bandwidth and its delay plus the command's hold (``firmware_py.core.stance``)."""
    return admittance_for_phase_margin(
        device.k_peak_n_per_mm,
        device.drive_bandwidth_hz,
        device.loop_delay_ms / 1000.0 + HOLD_S,
        device.phase_margin_deg,
    )

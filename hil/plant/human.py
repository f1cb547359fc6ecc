"""The emulated person: gait progression on a treadmill belt, and the ankle under assistance.

**Progression.** Each leg has a gait phase (cycles, 0 at each heel strike). Its rate is
``1 / T`` with ``T`` the stride time of the gait at the person's walking speed, varied stride
to stride (``stride_cv``). While the foot is on the belt (stance), the stance progresses with
the belt: the rate is scaled by ``belt_speed / walking_speed``, so a backward perturbation (the
belt slowed) stretches the stance, a forward one (the belt sped up) shortens it, and the shank
angle and the moment, being functions of the phase, follow the progression and not the clock.
The walking speed itself follows the belt slowly (``adaptation_s``): a 0.2 s perturbation
leaves it unchanged; the 0.5 m/s^2 speed changes of Fig. S8 are followed, and the gait's shape
and stride time change with it.

**Coupling.** The cable's force acts on the ankle with the subject's lever arm. The ankle in
stance is a spring of quasi-stiffness ``k_ankle`` (N m/deg per kg of body mass): the assistive
torque ``F r`` plantarflexes it by ``F r / k`` degrees, which lowers the forefoot (the shank,
carried by the body's progression, is left as it is). The smaller dorsiflexion feeds back into
the cable's stretch: the loop is closed. The foot turns with the yield, so its rate is in the
foot's pitch rate too (what its gyroscope measures). Table 1 of the paper reports the ankle's
range shrinking by a few degrees with assistance; 0.08 N m/deg/kg (about 6 N m/deg at 74 kg)
gives 1.9 deg at 15 % BW.

The yield follows the torque with a lag (``YIELD_TIME_CONSTANT_S``): the foot and the limb have
inertia, and the muscles' short-range stiffness answers first. An instantaneous yield, stepped
at 1 ms, would also be a numerical loop (force, yield, stretch, force) whose gain per step is
``K r^2 / k`` (0.5-1.5 on a stiff suit): above one it rings at 500 Hz, a force and a gyro rate
that flip sign every millisecond. Through the lag the loop is a first-order one, stable for any
suit stiffness below ``2 tau / dt`` times that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hil.gait_model import GaitShape, gait_shape

SPEED_QUANTUM = 0.01  # m/s: gait shapes are cached at this resolution
START_PHASE = 0.3  # mid-stance, foot flat: where the left leg starts from standing
INITIATION_S = 1.0
#: the ankle's yield lags its torque (judgement: the foot's and the shank's inertia against the
#: ankle's 6 N m/deg, and the muscles' short-range response, a few to ten milliseconds)
YIELD_TIME_CONSTANT_S = 0.010


@dataclass(frozen=True, slots=True)
class PersonParams:
    activity: str = "LW"
    speed: float = 1.33  # m/s, the treadmill's set speed
    slope_deg: float | None = None  # None: the activity's default (RA +10, RD -10)
    mass_kg: float = 74.0
    lever_arm_mm: float = 100.0
    stride_cv: float = 0.02  # stride-to-stride variability of the stride time
    adaptation_s: float = 1.5
    k_ankle_nm_per_deg_kg: float = 0.08


@dataclass(slots=True)
class LegKinematicsTruth:
    """One leg's true motion now (built every millisecond)."""

    shank_angle: float  # deg
    shank_rate: float  # deg/s
    foot_pitch: float  # deg, with the assistance's plantarflexion
    foot_rate: float
    ankle_moment: float  # N m/kg, biological
    in_stance: bool

    @property
    def dorsiflexion(self) -> float:
        return self.shank_angle + self.foot_pitch


class LegProgression:
    """One leg's gait phase, advanced step by step."""

    def __init__(self, phase0: float, rng: np.random.Generator, stride_cv: float) -> None:
        self.phase = phase0
        self.rng = rng
        self.stride_cv = stride_cv
        self._stride = math.floor(phase0)
        self._factor = 1.0
        self.heel_strikes: list[float] = []
        self.foot_offs: list[float] = []
        self._was_stance = False
        self.direction = 1.0  # -1: walking backward (the gait time-reversed)
        self.held_until = -math.inf  # a stumble: the swing foot caught until then
        self._catch_for: float | None = None  # a stumble to come, at the next mid-swing

    def held(self, t: float) -> bool:
        return t < self.held_until

    def catch_next_swing(self, duration_s: float) -> None:
        """A stumble: at its next mid-swing the foot is caught for ``duration_s``."""
        self._catch_for = duration_s

    def step(self, t: float, dt: float, shape: GaitShape, belt_ratio: float) -> None:
        frac = self.phase - math.floor(self.phase)
        stance = frac < shape.foot_off_phase
        if self._catch_for is not None and frac >= 0.5 * (1.0 + shape.foot_off_phase):
            self.held_until, self._catch_for = t + self._catch_for, None
        if t < self.held_until:  # held (a stumble); inline, twice a millisecond
            return
        rate = 1.0 / (shape.stride_time * self._factor)
        if stance:
            rate *= belt_ratio if belt_ratio > 0.0 else 0.0  # max(0.0, ...), without its call
        self.phase += self.direction * rate * dt
        stride = math.floor(self.phase)
        now_frac = self.phase - stride
        if self.direction < 0.0:  # backward: the foot lands as toe-off reversed, lifts at 0
            if stride != self._stride:
                self._stride = stride
                self.foot_offs.append(t + dt)
            if not stance and now_frac < shape.foot_off_phase:
                self.heel_strikes.append(t + dt)
            return
        if stride != self._stride:
            self._stride = stride
            self._factor = 1.0 + self.stride_cv * float(self.rng.standard_normal())
            self.heel_strikes.append(t + dt)
        if stance and now_frac >= shape.foot_off_phase:
            self.foot_offs.append(t + dt)

    @property
    def fraction(self) -> float:
        return self.phase - math.floor(self.phase)


class Person:
    """Both legs on one belt; the right leg half a stride behind the left."""

    def __init__(self, params: PersonParams, seed: int = 0, start_s: float = 5.0) -> None:
        self.params = params
        self.start_s = start_s
        rng = np.random.default_rng(seed)
        # Both feet flat at the start: the left leg in mid-stance, the right half a cycle on.
        self.legs = {
            side: LegProgression(
                START_PHASE + offset, np.random.default_rng(rng.integers(1 << 31)), params.stride_cv
            )
            for side, offset in (("left", 0.0), ("right", 0.5))
        }
        self.t = 0.0
        self.walking_speed = params.speed
        self.belt_speed = params.speed
        self._shapes: dict[int, GaitShape] = {}
        self._shape_speed = math.nan  # the walking speed ``_shape`` is for (none yet)
        self._shape: GaitShape | None = None
        self.k_ankle = params.k_ankle_nm_per_deg_kg * params.mass_kg  # N m/deg
        self._yield_state = {side: (0.0, 0.0, 0.0) for side in self.legs}  # t, deg, deg/s
        self.yield_time_constant_s = YIELD_TIME_CONSTANT_S
        self.stop_s = math.inf  # stand_still: when the person began to stop

    def shape(self) -> GaitShape:
        """The gait at the walking speed now, one per ``SPEED_QUANTUM`` of speed (each built
        once); asked for three times a millisecond, looked up only when the speed moved."""
        if self.walking_speed != self._shape_speed:
            key = round(self.walking_speed / SPEED_QUANTUM)
            shape = self._shapes.get(key)
            if shape is None:
                shape = gait_shape(self.params.activity, key * SPEED_QUANTUM, self.params.slope_deg)
                self._shapes[key] = shape
            self._shape, self._shape_speed = shape, self.walking_speed
        return self._shape

    def walking(self, t: float) -> bool:
        return t >= self.start_s

    # -- what a person may do (the faults of hil.faults) -----------------------------------------
    def stumble(self, side: str, t: float, duration_s: float) -> None:
        """The leg's swing foot is caught at its next mid-swing for ``duration_s``."""
        self.legs[side].catch_next_swing(duration_s)

    def stand_still(self, t: float) -> None:
        """From ``t`` the person comes to a stand: the gait blends into upright standing over
        ``INITIATION_S``, the reverse of the gait's start."""
        self.stop_s = t

    def walk_backward(self, t: float) -> None:
        """From ``t`` the person walks backward: the gait time-reversed (backward walking's
        joint angles are close to forward walking's played backward: Thorstensson 1986,
        Grasso et al. 1998)."""
        for leg in self.legs.values():
            leg.direction = -1.0

    def step(self, t: float, dt: float, belt_speed: float) -> None:
        """Advance both legs from ``t`` to ``t + dt`` on a belt moving at ``belt_speed``."""
        self.belt_speed = belt_speed
        self.t = t + dt
        if not self.walking(t + dt):
            return
        alpha = dt / self.params.adaptation_s
        self.walking_speed += alpha * (belt_speed - self.walking_speed)
        shape = self.shape()
        ratio = belt_speed / self.walking_speed if self.walking_speed > 0 else 1.0
        for leg in self.legs.values():
            leg.step(t, dt, shape, ratio)

    def _yield(self, side: str, target_deg: float) -> tuple[float, float]:
        """The ankle's yield (deg) and its rate (deg/s), lagging the torque's ``target_deg``
        (exact first-order step; once per time step). The foot turns with it, so its
        gyroscope sees the rate too."""
        last_t, angle, rate = self._yield_state[side]
        if self.t > last_t:
            decay = math.exp(-(self.t - last_t) / self.yield_time_constant_s)
            new_angle = target_deg + (angle - target_deg) * decay
            rate = (target_deg - new_angle) / self.yield_time_constant_s
            angle = new_angle
            self._yield_state[side] = (self.t, angle, rate)
        return angle, rate

    def kinematics(self, side: str, force_n: float) -> LegKinematicsTruth:
        """The leg's angles now, the ankle yielding to the cable force in stance."""
        leg = self.legs[side]
        if self.t < self.start_s:  # standing upright, foot flat
            return LegKinematicsTruth(0.0, 0.0, 0.0, 0.0, 0.0, True)
        shape = self.shape()
        fraction = leg.fraction
        shank, shank_slope, foot, foot_slope, moment = shape.table.evaluate(fraction)
        rate = leg.direction / shape.stride_time
        stance = fraction < shape.foot_off_phase
        if stance:
            rate *= self.belt_speed / self.walking_speed if self.walking_speed > 0 else 1.0
        if self.t < leg.held_until:  # leg.held, inline (twice a millisecond)
            rate = 0.0
        shank_rate, foot_rate = shank_slope * rate, foot_slope * rate
        # Gait initiation: from standing into the gait over INITIATION_S (a smoothstep blend);
        # stopping (stand_still) is the same blend played backward.
        # (comparisons, not min and max: each call costs ~70 ns on 3.11, twice a millisecond)
        starting = (self.t - self.start_s) / INITIATION_S
        stopping = 1.0 - (self.t - self.stop_s) / INITIATION_S
        u = stopping if stopping < starting else starting
        if u < 1.0:
            u = u if u > 0.0 else 0.0
            w = u * u * (3.0 - 2.0 * u)
            dw = 6.0 * u * (1.0 - u) / INITIATION_S
            if self.t > self.stop_s:
                dw = -dw
            shank_rate = w * shank_rate + dw * shank
            foot_rate = w * foot_rate + dw * foot
            shank, foot, moment = w * shank, w * foot, w * moment
        torque_nm = force_n * self.params.lever_arm_mm / 1000.0 if stance else 0.0
        yield_deg, yield_rate = self._yield(side, torque_nm / self.k_ankle)
        return LegKinematicsTruth(
            shank, shank_rate, foot - yield_deg, foot_rate - yield_rate, moment, stance
        )

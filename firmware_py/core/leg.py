"""One leg's controller: the IMU-rate tracker and the 1 kHz control law behind the supervisor.

Data File S2 runs IMU processing (100 Hz), the load cell (1 kHz) and control (1 kHz) as threads
sharing variables. Here they are two pure entry points on one object, called by whatever shell
drives them (the CANopen master on SYNC, the lock-step rig, a test):

* ``on_imu(kinematics)`` at every IMU sample: gait events, windows, the profile estimate;
* ``step(t, feedback)`` every control period: the velocity command.

Between IMU samples the shank and ankle angles are predicted at 1 kHz
(``firmware_py.core.prediction``), so the force set point moves smoothly rather than in 10 ms
steps, and the feedforward integrates the ankle's actual rotation.
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_py.core.angles import LegKinematics
from firmware_py.core.gait_events import FOOT_CONTACT, GaitEvent
from firmware_py.core.gait_tracker import GaitTracker
from firmware_py.core.prediction import AnglePredictor
from firmware_py.core.stance import StanceForceController
from firmware_py.core.supervisor import (
    ASSIST,
    DONE,
    ENABLED_MODES,
    FAULT,
    PRETENSION,
    RELEASE,
    RELEASE_MARGIN_MM,
    SHUTDOWN,
    SILENT,
    Fault,
    Mode,
    check_limits,
    fault_release_target,
    limit_speed,
    slack_move,
)
from firmware_py.core.swing import SwingController
from firmware_py.core.tendon import (
    DEG,
    TendonModel,
    baseline_from_pretension,
    estimate_migration,
)
from firmware_py.params import ControllerParams

#: Force at which a stance's "initial tightening" is taken for the migration estimate (Eq. 7),
#: and the number of control periods averaged from there.
MIGRATION_SAMPLE_FORCE_N = 15.0
MIGRATION_SAMPLES = 20


@dataclass(slots=True)
class DriveFeedback:
    """What one control period reads: drive position and speed, and the load cell.

    Value types of the 1 kHz path are slotted dataclasses, built fresh every period and never
    changed after. Not frozen: a frozen one sets each field through ``object.__setattr__`` and
    takes 530 ns to build where this takes 110 ns. Not NamedTuples: a NamedTuple's field is a
    descriptor CPython 3.11 does not specialise, 15 ns a read against 4.5 ns for a slot, and
    the loop builds a dozen of these and reads a hundred fields each millisecond (a NamedTuple
    also builds in 180 ns; measured here with ``timeit``)."""

    retraction_mm: float  # x, pulley angle times radius
    retraction_rate_mm_s: float
    force_n: float  # F_meas


@dataclass(slots=True)
class LegCommand:
    """What one control period writes, with the signals worth logging."""

    velocity_mm_s: float  # retraction speed command
    enable: bool  # drive in Operation Enabled
    mode: Mode
    in_stance: bool
    f_des: float = 0.0
    v_fb: float = 0.0
    v_ff: float = 0.0


#: What a shell commands before the controller runs (the standing calibration): the drive
#: enabled at zero speed, holding the cable where it is.
HOLD_BEFORE_CALIBRATION = LegCommand(0.0, True, PRETENSION, False)


class LegController:
    """Supervisor, stance tracking and swing quasi-slack control of one leg."""

    # Slotted, as ControllerMaster is: past 30 instance attributes CPython 3.11 no longer
    # specialises their loads, and a leg's are read every millisecond.
    # fmt: off
    __slots__ = (
        "_await_contact", "_contact_shank", "_flat_in_swing", "_foot_flat_since", "_last_f_des",
        "_last_fb", "_last_t", "_migration_pending", "_migration_samples", "_mode_since",
        "_pretension_start", "_release_to", "_shank_still_since", "_shutdown_requested_at",
        "_static_since", "_sup", "_walking", "assisted_contacts", "df_predictor", "fault",
        "home_mm", "max_dorsiflexion", "mode", "name", "params", "phases_inverted",
        "pretensioned", "release_mm", "shank_predictor", "silent_contacts", "stance", "swing",
        "tendon", "tracker",
    )
    # fmt: on

    def __init__(self, params: ControllerParams, name: str = "leg") -> None:
        self.params = params
        self._sup = params.supervisor
        self.name = name
        self.tracker = GaitTracker(params.profile, params.events, params.estimator)
        self.stance = StanceForceController(params.stance)
        stance = params.stance
        self.swing = SwingController(params.swing, stance.k_all, admittance_b=stance.admittance_b)
        self.tendon = TendonModel(params.stance.k_all, params.subject.lever_arm_mm)
        imu_period = 1.0 / params.imu_rate_hz
        lead, gain = params.imu_latency_s, params.imu_angle_correction
        self.shank_predictor = AnglePredictor(imu_period, lead, gain)
        self.df_predictor = AnglePredictor(imu_period, lead, gain)
        self.mode = PRETENSION
        self.fault: Fault | None = None
        self.home_mm: float | None = None  # retraction at power-up: the initial position
        self.release_mm = 0.0
        self.pretensioned = False  # the baseline found, release_mm set
        self.max_dorsiflexion = -90.0  # deg, the most the ankle has shown since power-up
        self.silent_contacts = 0
        self.assisted_contacts = 0
        self._mode_since = 0.0
        self._pretension_start = 0.0
        self._static_since: float | None = None
        self._shank_still_since: float | None = None
        self._foot_flat_since: float | None = None
        self.phases_inverted = False  # the foot is on the ground in the events' swing
        self._flat_in_swing = False  # ...in the swing in progress
        self._walking = False  # a foot contact seen: no longer the standing start
        self._await_contact = False
        self._contact_shank: float | None = None  # the shank angle at this stride's contact
        self._migration_pending = False
        self._migration_samples: list[float] = []
        self._last_t: float | None = None
        self._last_f_des = 0.0
        self._last_fb: DriveFeedback | None = None
        self._release_to: float | None = None  # a fault's release: the retraction to reach
        self._shutdown_requested_at: float | None = None

    # -- IMU rate ------------------------------------------------------------------------------
    def on_imu(self, kin: LegKinematics) -> GaitEvent | None:
        event = self.tracker.step(kin)
        self.shank_predictor.measure(kin.t, kin.shank_angle, kin.shank_rate)
        self.df_predictor.measure(kin.t, kin.dorsiflexion, kin.dorsiflexion_rate)
        self._update_static(kin)
        self._check_phases(kin)
        self.max_dorsiflexion = max(self.max_dorsiflexion, kin.dorsiflexion)
        if event is not None:
            if event.kind is FOOT_CONTACT:
                self._contact_shank = kin.shank_angle
            self._on_event(event)
        return event

    @property
    def foot_static(self) -> bool:
        s = self._static_since
        latest = self.tracker.latest
        return s is not None and latest is not None and latest.t - s >= self._sup.static_time_s

    def _rates_quiet(self, kin: LegKinematics) -> bool:
        limit = self._sup.static_rate_dps
        return abs(kin.shank_rate) < limit and abs(kin.foot_rate) < limit

    def _update_static(self, kin: LegKinematics) -> None:
        if self._rates_quiet(kin):
            if self._static_since is None:
                self._static_since = kin.t
        else:
            self._static_since = None
        if abs(kin.shank_rate) < self._sup.stalled_shank_rate_dps:
            if self._shank_still_since is None:
                self._shank_still_since = kin.t
        else:
            self._shank_still_since = None

    def _check_phases(self, kin: LegKinematics) -> None:
        """Whether the events' stance and swing are the foot's own (``phases_inverted``).

        A foot flat on the ground turns slower than ``foot_flat_rate_dps`` for long stretches
        of every walking stance; a swinging foot never does for more than a moment. In the
        mean curves of ``../shared/gait`` (40 deg/s): every walking stance has a stretch of
        at least 130 ms (1.3 m/s), no swing one of more than 45 ms (0.7 m/s). A foot that
        stays flat for ``foot_flat_time_s`` in what the events call swing is on the ground:
        the person walks backward, the maximum foot pitch of Data File S2's contact comes as
        the foot leaves the ground, and Eq. 1 would pull in the air. Assistance waits until
        a whole swing has passed without it (running's stance, flat for 63 ms at most, could
        not prove the opposite). Before the first contact the person stands: not counted."""
        sup = self._sup
        if abs(kin.foot_rate) >= sup.foot_flat_rate_dps or not self._walking:
            self._foot_flat_since = None
            return
        if self._foot_flat_since is None:
            self._foot_flat_since = kin.t
        if kin.t - self._foot_flat_since >= sup.foot_flat_time_s and not self.tracker.in_stance:
            self._flat_in_swing = True
            self.phases_inverted = True

    @property
    def shank_stalled(self) -> bool:
        """Eq. 1's phase has stopped: the shank has not turned for ``stalled_shank_time_s``.
        In walking it never stops within a stance (at least 16 deg/s in the slowest mean
        curve of ``../shared/gait``, 0.7 m/s); a person who stops in mid-stride does, and
        the desired force frozen at that shank angle (10 N at 0 deg) is not assistance."""
        s = self._shank_still_since
        latest = self.tracker.latest
        return (
            s is not None and latest is not None and latest.t - s >= self._sup.stalled_shank_time_s
        )

    def _on_event(self, event: GaitEvent) -> None:
        if event.kind is FOOT_CONTACT:
            self.phases_inverted = self._flat_in_swing  # the swing that ended decides
            self._walking = True
            if self.mode is SILENT:
                self.silent_contacts += 1
            elif self.mode is ASSIST:
                self.assisted_contacts += 1
                self._await_contact = False
                self.stance.reset()
                self.swing.end_swing()
                self._migration_pending = True
                self._migration_samples.clear()
        else:
            self._flat_in_swing = False
            if self.mode is SILENT and self.silent_contacts >= self._sup.silent_strides:
                self._enter_assist()
            if self.mode is ASSIST:
                self.swing.begin_swing()

    def _enter_assist(self) -> None:
        """Five silent strides done: start from a tendon just taut with the swing's target
        force (Eq. 6), and let Eq. 8 refine that stride by stride."""
        self.swing.set_point_mm = self.params.swing.target_max_force / self.tendon.k_all
        self._set_mode(ASSIST, self._last_t or 0.0)

    # -- control rate --------------------------------------------------------------------------
    def step(self, t: float, fb: DriveFeedback) -> LegCommand:
        dt = 1.0 / self.params.control_rate_hz if self._last_t is None else t - self._last_t
        self._last_t = t
        theta = self.shank_predictor.advance(t)
        self.df_predictor.advance(t)
        if self.home_mm is None:
            self.home_mm = fb.retraction_mm
            self._pretension_start = t
            self._mode_since = t
        self._last_fb = fb
        if self.mode is FAULT:
            return self._fault_step(t, fb)
        if self.mode is DONE:
            return LegCommand(0.0, False, self.mode, self.tracker.in_stance)
        problem = check_limits(self._sup, self.home_mm, fb.retraction_mm, fb.force_n)
        problem = problem or self._imu_problem(t)
        if problem:
            self.trip(problem, t)
            return self._fault_step(t, fb)
        if self._shutdown_requested_at is not None and self._may_shut_down(t, theta):
            self._set_mode(SHUTDOWN, t)
            self._shutdown_requested_at = None
        cmd = self._mode_step(t, dt, fb, theta)
        self._last_f_des = cmd.f_des
        velocity = cmd.velocity_mm_s
        if self.mode is ASSIST:
            shank_still = abs(self.shank_predictor.gyro_rate) < self._sup.stalled_shank_rate_dps
            if cmd.in_stance and shank_still:
                velocity = min(velocity, 0.0)  # the phase stands still: no more force
            elif self._no_force_wanted(cmd.f_des, theta):
                velocity = min(velocity, self._sup.slack_retraction_mm_s)  # wind in slowly
        speed = limit_speed(self._sup, self.home_mm, fb.retraction_mm, velocity)
        return LegCommand(
            speed,
            self.mode in ENABLED_MODES,
            self.mode,
            cmd.in_stance,
            cmd.f_des,
            cmd.v_fb,
            cmd.v_ff,
        )

    def _no_force_wanted(self, f_des: float, theta: float, past_peak_only: bool = False) -> bool:
        """Swing, or a stance outside the profile: before it (unless ``past_peak_only``), or
        past its peak where F_des has fallen below the assistance's end (the Gaussian's tail
        never reaches 0)."""
        past_peak = theta > self.tracker.in_force.mu
        if f_des <= 0.0 and (past_peak or not past_peak_only):
            return True
        return past_peak and f_des < self._sup.assistance_end_force_n

    def trip(self, reason: str, t: float, source: str | None = None, release: bool = True) -> None:
        """Go to the safe state and remember why: the cable released, then the drive disabled.

        "Zero the motor speed after the actuation cable being released" (Data File S2, thread
        3 line 24): where the drive can still be trusted to move (``release``; not when the
        drive itself is the fault), it first pays the cable out at full speed by the stretch
        the largest plausible force puts in it (``supervisor.fault_release_target``), for
        ``fault_release_max_s`` at most, and is disabled there. A disabled gearmotor would only
        yield to the cable: 65-146 ms from 100 N to 5 N on the rig, against ~25 ms paid out."""
        if self.mode is FAULT:
            if not release:
                self._release_to = None  # a later fault that forbids motion ends the release
            return
        enabled = self.mode in ENABLED_MODES
        self.fault = Fault(source or f"{self.name} leg", reason, t)
        self._set_mode(FAULT, t)
        fb = self._last_fb
        if not (release and enabled and fb is not None):
            return
        model = self.tendon.predicted_force(fb.retraction_mm, self.df_predictor.angle)
        self._release_to = fault_release_target(
            self._sup, fb.retraction_mm, (fb.force_n, self._last_f_des, model), self.tendon.k_all
        )

    def _fault_step(self, t: float, fb: DriveFeedback) -> LegCommand:
        """The safe state: the cable's release while it lasts, then the drive disabled."""
        target, sup = self._release_to, self._sup
        stance = self.tracker.in_stance
        releasing = target is not None and fb.retraction_mm > target
        if releasing and t - self._mode_since < sup.fault_release_max_s:
            assert self.home_mm is not None
            v = limit_speed(sup, self.home_mm, fb.retraction_mm, -sup.max_speed_mm_s)
            return LegCommand(v, True, self.mode, stance)
        self._release_to = None
        return LegCommand(0.0, False, self.mode, stance)

    def request_shutdown(self) -> None:
        """End the run: at the next control period, or, in an assisted stance, once its
        assistance is over (``_may_shut_down``)."""
        if self.mode in (FAULT, DONE, SHUTDOWN):
            return
        if self._shutdown_requested_at is None:
            self._shutdown_requested_at = self._last_t or 0.0

    def _may_shut_down(self, t: float, theta: float) -> bool:
        """Not in the middle of a stride's assistance: the cable is taut there, and stopping
        unloads it no faster than the cable and the ankle allow (up to 31 N after the request,
        measured when the shutdown did not wait). A stance ends within a second, and the
        wait never lasts longer."""
        assisting = (
            self.mode is ASSIST
            and self.tracker.in_stance
            and not self._await_contact
            and not self.foot_static
            and not self._no_force_wanted(self._last_f_des, theta, past_peak_only=True)
        )
        requested = self._shutdown_requested_at
        assert requested is not None
        return not assisting or t - requested >= self._sup.shutdown_wait_max_s

    def _imu_problem(self, t: float) -> str | None:
        if self.mode not in (SILENT, ASSIST):
            return None
        latest = self.tracker.latest
        age = t - latest.t if latest is not None else t - self._mode_since
        if age > self._sup.imu_timeout_s:
            return f"no IMU sample for {age * 1000:.0f} ms"
        return None

    def _set_mode(self, mode: Mode, t: float) -> None:
        self.mode = mode
        self._mode_since = t

    def _mode_step(self, t: float, dt: float, fb: DriveFeedback, theta: float) -> LegCommand:
        sup = self._sup
        x = fb.retraction_mm
        stance = self.tracker.in_stance
        if self.mode is PRETENSION:
            return self._pretension(t, fb)
        if self.mode is RELEASE:
            if abs(x - self.release_mm) <= sup.position_tolerance_mm:
                self._set_mode(SILENT, t)
            elif t - self._mode_since > sup.move_timeout_s:
                self.trip("release did not reach the slack position in time", t)
            return LegCommand(self._slack_move(self.release_mm, fb), True, self.mode, stance)
        if self.mode is SHUTDOWN:
            target = self.shutdown_position_mm
            # there, or slacker: where the ankle has taken the taut point past it, the move
            # keeps the margin (slack_move) and the drive may be disabled there
            if x - target <= sup.position_tolerance_mm:
                self._set_mode(DONE, t)
                return LegCommand(0.0, False, self.mode, stance)
            if t - self._mode_since > sup.move_timeout_s:
                self.trip("shutdown did not reach the slack position in time", t)
            return LegCommand(self._slack_move(target, fb), True, self.mode, stance)
        if self.mode is SILENT or self.foot_static:
            # Fully slack while silent or while the foot is static; resume at the next contact.
            self._await_contact = self.mode is ASSIST
            return LegCommand(self._slack_move(self.release_mm, fb), True, self.mode, stance)
        if stance and (self._shank_reversed(theta) or self.shank_stalled):
            self._await_contact = True  # this stride's phase ran backward or stopped: slack
        if self._await_contact or self.phases_inverted:
            return LegCommand(self._slack_move(self.release_mm, fb), True, self.mode, stance)
        if stance:
            return self._stance_step(t, dt, fb, theta)
        taut = self.tendon.taut_position(self.df_predictor.angle)
        r = self.tendon.lever_arm_mm * DEG
        # the feedforward follows the integrated angle (rate and correction, or the set point
        # drifts off the taut point in a fast swing); the damping acts against the gyroscopes'
        # rate alone: the correction carries ~25 deg/s of angle-sample noise at 100 Hz, which
        # the damping would pass on Kd-fold
        taut_rate, gyro_rate = -r * self.df_predictor.rate, -r * self.df_predictor.gyro_rate
        v = self.swing.step(dt, x, fb.retraction_rate_mm_s, fb.force_n, taut, taut_rate, gyro_rate)
        return LegCommand(v, True, self.mode, False)

    @property
    def shutdown_position_mm(self) -> float:
        """Where a shutdown leaves the disabled drive: the initial position, or slacker: the
        released one, and a margin beyond the taut point of the most dorsiflexed ankle seen
        (Eq. 6). The drive is free once disabled and the ankle goes on: at the initial
        position running's stance pulled the cable to 53 N against the gear train, at the
        released one (slack for 28 deg) still to 12 N (measured)."""
        home = self.home_mm
        assert home is not None
        if not self.pretensioned:
            return home
        widest = self.tendon.taut_position(self.max_dorsiflexion) - RELEASE_MARGIN_MM
        lowest = home + self._sup.min_position_mm + self._sup.position_tolerance_mm
        return max(lowest, min(home, self.release_mm, widest))

    def _shank_reversed(self, theta: float) -> bool:
        """Eq. 1's phase, the shank angle, has gone back past its value at foot contact."""
        contact = self._contact_shank
        return contact is not None and theta < contact - self._sup.shank_reversal_deg

    def _slack_move(self, target: float, fb: DriveFeedback) -> float:
        """A move to ``target`` that keeps ahead of the ankle (``supervisor.slack_move``)."""
        taut = self.tendon.taut_position(self.df_predictor.angle)
        taut_rate = -self.tendon.lever_arm_mm * self.df_predictor.rate * DEG
        return slack_move(
            self._sup, target, fb.retraction_mm, taut, taut_rate, fb.force_n, self.swing.force_gain
        )

    def _pretension(self, t: float, fb: DriveFeedback) -> LegCommand:
        """Wind in slowly while the user stands still; the first sample at the pretension force
        gives the baseline x0 (Eq. 6). A leg that moves pauses it."""
        sup = self._sup
        x = fb.retraction_mm
        if fb.force_n >= sup.pretension_force_n:
            latest = self.tracker.latest
            theta_df = latest.dorsiflexion if latest is not None else 0.0
            x0 = baseline_from_pretension(
                x, fb.force_n, theta_df, self.tendon.k_all, self.tendon.lever_arm_mm
            )
            self.tendon = TendonModel(self.tendon.k_all, self.tendon.lever_arm_mm, x0, 0.0)
            self.release_mm = x0 - sup.release_slack_mm
            self.pretensioned = True
            self._set_mode(RELEASE, t)
            return LegCommand(0.0, True, self.mode, self.tracker.in_stance)
        assert self.home_mm is not None
        latest = self.tracker.latest
        if latest is not None and not self._rates_quiet(latest):
            return LegCommand(0.0, True, self.mode, self.tracker.in_stance)  # wait: not standing
        if x - self.home_mm > sup.pretension_max_travel_mm:
            self.trip(f"pretension found no force after {sup.pretension_max_travel_mm:.0f} mm", t)
            return LegCommand(0.0, False, self.mode, self.tracker.in_stance)
        return LegCommand(sup.pretension_speed_mm_s, True, self.mode, self.tracker.in_stance)

    def _stance_step(self, t: float, dt: float, fb: DriveFeedback, theta: float) -> LegCommand:
        kin = self.tracker.latest
        assert kin is not None
        if self._migration_pending and fb.force_n >= MIGRATION_SAMPLE_FORCE_N:
            # Eq. 7, once per cycle at the first tightening, averaged over a few milliseconds
            # with the latency-compensated ankle angle: one raw sample carries the IMU's delay
            # times a fast ankle rotation, millimetres of error at r = 100 mm.
            self._migration_samples.append(
                estimate_migration(
                    self.tendon, fb.retraction_mm, fb.force_n, self.df_predictor.angle
                )
            )
            if len(self._migration_samples) >= MIGRATION_SAMPLES:
                m = sum(self._migration_samples) / len(self._migration_samples)
                self.tendon = self.tendon.with_migration(m)
                self._migration_samples.clear()
                self._migration_pending = False
        f_des, f_des_rate = self.tracker.desired_force_and_rate(
            t, theta, self.shank_predictor.rate, self.params.amplitude_n
        )
        cmd = self.stance.step(
            dt,
            f_des,
            f_des_rate,
            fb.force_n,
            self.df_predictor.rate,
            self.tendon,
            fb.retraction_mm,
            self.df_predictor.angle,
        )
        return LegCommand(cmd.velocity, True, self.mode, True, f_des, cmd.feedback, cmd.feedforward)

"""Controller parameters: the paper's Table S1 as defaults, its Table S2 as the subject list.

Units used throughout the control core:

* angles in degrees, angular rates in deg/s (as the paper and its Data File S2);
* cable lengths and positions in mm, cable speeds in mm/s, forces in N, time in s.

**Sign convention (used everywhere, written down once).** ``x`` is the cable *retraction* at the
pulley: positive winds cable in and tightens the artificial tendon. Every speed command is a
retraction speed, positive = pull. The paper writes its tendon model (Eqs. 4-8) in terms of the
tendon length ``L``, which shortens as the motor retracts; ``firmware_py.core.tendon`` derives the
mapping between the two once, and the other modules use retraction only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

GRAVITY = 9.81  # m/s^2


@dataclass(frozen=True, slots=True)
class Subject:
    """A participant of Table S2: body mass and the exoskeleton's ankle lever arm."""

    name: str
    mass_kg: float
    height_m: float
    lever_arm_mm: float

    @property
    def body_weight_n(self) -> float:
        return self.mass_kg * GRAVITY


#: Table S2 of the paper (mass, height, lever arm r).
SUBJECTS: dict[str, Subject] = {
    s.name: s
    for s in (
        Subject("P1", 74.0, 1.74, 100.0),
        Subject("P2", 75.0, 1.73, 90.0),
        Subject("P3", 80.0, 1.82, 110.0),
        Subject("P4", 70.0, 1.73, 90.0),
        Subject("P5", 68.0, 1.77, 95.0),
        Subject("P6", 70.0, 1.80, 110.0),
        Subject("P7", 70.0, 1.72, 85.0),
        Subject("P8", 68.0, 1.72, 85.0),
    )
}


@dataclass(frozen=True, slots=True)
class ProfileParams:
    """Dual-Gaussian profile (Eq. 1) and its stride-wise update (Eqs. 2-3, Data File S2)."""

    assist_fraction: float = 0.15  # A, fraction of body weight (Table S1: 15 % or 20 %)
    sigma1_initial: float = 10.0  # deg (Table S1)
    sigma2_initial: float = 5.0  # deg (Table S1)
    mu_initial: float = 15.0  # deg (Table S1)
    update_gain: float = 0.3  # Data File S2 line 16
    # "Normal" bounds on one stride's deltas (Data File S2 line 15): a stride whose delta
    # exceeds these is treated as an outlier and the previous parameters are kept.
    max_delta_sigma: float = 12.0  # deg
    max_delta_mu: float = 25.0  # deg
    # Plausible range of the new targets: a window that does not rise and fall (target <= 0)
    # or a half wider than max_sigma drops the stride; a positive target below min_sigma is
    # raised to it.
    min_sigma: float = 0.5  # deg
    max_sigma: float = 30.0  # deg
    # Centred moving average (IMU samples) of the dorsiflexion window before its maximum is
    # searched: 9 samples = 90 ms at 100 Hz (see StanceWindow.theta_mdf).
    mdf_smoothing_samples: int = 9
    # Among local maxima within this of the maximum dorsiflexion, the last one is taken. More
    # than the loading-response bump and push-off peak's half degree apart in level walking:
    # the assistance plantarflexes the ankle by up to F r / k (~1.9 deg at 15 % BW) at push-off,
    # which can sink the push-off peak under the bump.
    mdf_tie_tolerance_deg: float = 2.0


@dataclass(frozen=True, slots=True)
class GaitEventParams:
    """Extremum-seeking gait event detector (Data File S2 lines 22-29)."""

    # FootContact: a foot-pitch maximum confirmed once the pitch has fallen this far below it.
    fc_hysteresis_deg: float = 2.0
    # ...and the maximum must stand this far above the swing's lowest pitch (foot swung through).
    fc_min_rise_deg: float = 20.0
    min_swing_s: float = 0.15
    # FootOff: a pitch-rate minimum confirmed once the rate has risen by
    # max(fo_hysteresis_dps, fo_hysteresis_fraction * |minimum|) above it.
    fo_hysteresis_dps: float = 40.0
    fo_hysteresis_fraction: float = 0.25
    # ...the minimum must be a real push-off (below this rate), taken while the heel is up
    # (foot pitch below flat), which tells it from the foot slap just after contact.
    fo_max_rate_dps: float = -100.0
    fo_max_pitch_deg: float = 0.0
    # ...and once the shank has turned this far forward of its angle at FootContact: on a
    # decline the flat foot already pitches below zero, and slow descent's foot slap is a fast
    # pitch-down at a shank angle near the contact's (push-off comes 40-70 deg later).
    fo_min_shank_travel_deg: float = 20.0
    min_stance_s: float = 0.15


#: the estimator methods ``[estimator] method`` selects: the paper's, and issue 14's refinement
ESTIMATOR_METHODS = ("paper", "refined")


@dataclass(frozen=True, slots=True)
class EstimatorParams:
    """Which estimator reads the IMUs (issue 14), and the refined one's numbers.

    ``paper``: Data File S2 as printed. ``refined``: the paper's events, their times refined
    toward the force plate's (``firmware_py.core.gait_events_refined``), the peak placed in the
    stance's time, Eqs. 2-3's widths wider, and the falling half in time where the shank stops
    (``firmware_py.core.estimator``, ``firmware_py.core.profile``); the control's switching stays
    the paper's. Every number below was chosen on the development recordings of
    ``../shared/gait`` only (``jobs/replay_score.py``; the README has both sets' figures)."""

    method: str = "paper"
    # the contact at the impact's onset: where the foot's forefoot-down angular acceleration
    # first reached this share of its minimum, within this window after the maximum pitch
    fc_onset_fraction: float = 0.8
    fc_refine_window_s: float = 0.08
    # the foot-off where the foot's roll has slowed to this share of its fastest
    fo_recovery_fraction: float = 0.88
    # mu's target: the shank angle at this share of the stance's duration (where the
    # plantarflexion moment peaks in walking, 0.76-0.80; running's shank plateaus there)
    peak_stance_fraction: float = 0.78
    # Eqs. 2-3 with these divisors in place of 4: the moment rises from early stance and falls
    # until the toe-off, wider than the paper's halves
    sigma1_divisor: float = 3.5
    sigma2_divisor: float = 2.0
    # the falling half in time as well: past mu, the force also falls as a Gaussian in time
    # whose sigma is the last stride's time from mu to the foot-off over this divisor, and
    # the lower of the two is given (in running the shank stops at mu while the moment falls)
    fall_time_divisor: float = 2.0

    @property
    def refined(self) -> bool:
        return self.method == "refined"

    def __post_init__(self) -> None:
        if self.method not in ESTIMATOR_METHODS:
            raise ValueError(f"estimator method {self.method!r}: one of {ESTIMATOR_METHODS}")


@dataclass(frozen=True, slots=True)
class StanceParams:
    """Force tracking in stance (Eqs. 10-13)."""

    k_all: float = 12.5  # N/mm, coupled stiffness (Table S1, Fig. S3)
    # Eq. 10 maps a force error to a retraction speed, V = dF / (M s + B). Table S1 prints B in
    # N/mm and M in N/(s mm); for V in mm/s the units must be N s/mm and N s^2/mm.
    admittance_b: float = 15.7  # N s/mm
    admittance_m: float = 0.0  # N s^2/mm (M = 0 in the paper; M > 0 low-passes V_FB)
    # Cable engagement (an extension, 0 disables it): until the cable first carries the desired
    # force in a stance, wind in towards the tendon model's retraction for F_des (Eq. 6).
    takeup_gain: float = 40.0  # 1/s


@dataclass(frozen=True, slots=True)
class SwingParams:
    """Quasi-slack swing control (Eqs. 8-9)."""

    target_max_force: float = 3.0  # N (Eq. 8)
    kp: float = 23.0  # 1/s (Table S1)
    ki: float = 0.0001  # 1/s^2 (Table S1)
    kd: float = 1.8  # - (Table S1)
    max_step_mm: float = 4.0  # bound on one stride's change of the slack set point


@dataclass(frozen=True, slots=True)
class SupervisorParams:
    """Start-up, safety and shutdown (Data File S2, thread 3)."""

    silent_strides: int = 5  # no assistance in the first five gait cycles
    pretension_force_n: float = 20.0
    pretension_speed_mm_s: float = 15.0
    pretension_max_travel_mm: float = 80.0
    # Released position, this far below the taut baseline: slack enough for 28 deg of
    # dorsiflexion at a 100 mm lever arm, more than walking, running or ramps reach.
    release_slack_mm: float = 50.0
    position_speed_mm_s: float = 60.0  # speed limit of the release / shutdown moves
    position_gain: float = 8.0  # 1/s, P gain of the release / shutdown moves
    position_tolerance_mm: float = 0.5
    move_timeout_s: float = 5.0
    force_limit_n: float = 350.0  # a measured force above this stops everything
    # a cable cannot push: a reading below this is the load cell failing (normal runs here read
    # no less than -1.1 N after zeroing), and it stops everything too
    min_force_n: float = -25.0
    min_position_mm: float = -80.0  # motor position limits, relative to power-up
    max_position_mm: float = 120.0
    limit_horizon_s: float = 0.02  # speeds that would cross a limit within this are cut
    max_speed_mm_s: float = 500.0  # command saturation (drive and motor limit)
    # While no force is wanted (swing, stance outside the profile) the cable winds in no
    # faster than this: chasing a fast-plantarflexing ankle at full speed puts the cable at
    # its taut point just as the ankle turns, and the motor cannot reverse in time (swing
    # peaks of 50 N walking, 200 N walking backward, measured); paying out stays at full speed
    slack_retraction_mm_s: float = 150.0
    # Past the profile's peak, a stride's assistance ends where F_des falls below this
    assistance_end_force_n: float = 10.0
    # A shutdown asked for in an assisted stance waits for its end, this long at most
    shutdown_wait_max_s: float = 1.0
    static_rate_dps: float = 15.0  # foot static when shank and foot rates stay below...
    static_time_s: float = 0.6  # ...for this long
    # The shank angle is the profile's phase only while it advances through stance: a shank
    # this far behind its angle at the stride's foot contact runs backward (walking backward,
    # a stumble's step back), and the rest of the stride is slack
    shank_reversal_deg: float = 10.0
    # ...and one that turns slower than this for this long has stopped
    stalled_shank_rate_dps: float = 8.0
    stalled_shank_time_s: float = 0.05
    # A foot turning slower than this for this long is flat on the ground (in stance)
    foot_flat_rate_dps: float = 40.0
    foot_flat_time_s: float = 0.09
    imu_timeout_s: float = 0.1  # no new IMU sample for this long is a fault
    # after a fault, a drive still trusted pays the cable out at full speed for this long at
    # most before it is disabled (LegController.trip)
    fault_release_max_s: float = 0.05


@dataclass(frozen=True, slots=True)
class DeviceModel:
    """The device as identified over the bus (``exo identify``): the ``[device]`` table of a
    configuration. ``K_all`` and ``B`` follow from it (``firmware_py.config``)."""

    k_all_n_per_mm: float  # Eq. 6's K_all: the force-displacement curve's line
    k_peak_n_per_mm: float  # its slope at the top of the working range (the loop's stiffest)
    slack_mm: float
    loop_delay_ms: float  # from a command's SYNC to the encoder's answer
    drive_bandwidth_hz: float
    drive_damping: float
    phase_margin_deg: float = 60.0  # what B is set for


@dataclass(frozen=True, slots=True)
class ControllerParams:
    """Everything one leg's controller needs; both legs share one instance."""

    subject: Subject = field(default_factory=lambda: SUBJECTS["P1"])
    profile: ProfileParams = field(default_factory=ProfileParams)
    events: GaitEventParams = field(default_factory=GaitEventParams)
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    stance: StanceParams = field(default_factory=StanceParams)
    swing: SwingParams = field(default_factory=SwingParams)
    supervisor: SupervisorParams = field(default_factory=SupervisorParams)
    control_rate_hz: float = 1000.0  # Data File S2 thread 3
    imu_rate_hz: float = 100.0  # Data File S2 thread 1
    # Age of an IMU sample when it reaches the controller (the wireless link): the angles are
    # predicted this far ahead (firmware_py.core.prediction).
    imu_latency_s: float = 0.010
    # Share of each IMU sample's angle error folded into the 1 kHz prediction (1: land on every
    # sample; below 1: a complementary filter, see firmware_py.core.prediction).
    imu_angle_correction: float = 1.0
    # The identified device, when the configuration came from ``exo identify``; None: the
    # stiffness and B as configured (Table S1's by default).
    device: DeviceModel | None = None

    @property
    def amplitude_n(self) -> float:
        """A of Eq. 1 in newtons."""
        return self.profile.assist_fraction * self.subject.body_weight_n

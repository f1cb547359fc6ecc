"""Profile tracking in stance: force feedback with model-based feedforward (Eqs. 10-12).

Feedback maps the force error to a retraction speed through an admittance (Eq. 10)::

    V_FB = (F_des - F_meas) / (M s + B)

with M = 0 in the paper, where it is a plain gain 1/B; with M > 0 it is a first-order low-pass,
discretised exactly for a zero-order-held error. The feedforward is the rate of the tendon length
at the desired force (Eq. 12, ``firmware_py.core.tendon``)::

    V_FF = r dtheta_DF/dt - (1 / K_all) dF_des/dt

and the command is ``V_stance = V_FB - V_FF`` (Eq. 11), a retraction speed: the ankle
dorsiflexing lengthens the path, so the motor pays out; a rising desired force winds in. One
extension, ``StanceForceController.takeup``, engages a slack cable from the tendon model.

**Choosing B.** The paper tuned B on its device and notes that it depends on the pulley radius
and the reduction ratio, i.e. on the units its drive takes; Table S1's 15.7 cannot be carried
over as a cable-side gain. Read literally, in N s/mm, the force loop would close at
``K_all / B`` = 0.8 rad/s, a time constant of 1.3 s, longer than a stance.
``admittance_for_phase_margin`` sets B for a device from what sets the loop's stability: the
cable's stiffness, the drive's velocity-loop bandwidth and the delay from a force sample to the
motion it commands.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from firmware_py.core.tendon import TendonModel
from firmware_py.params import StanceParams

SLACK_FORCE_N = 4.0  # a cable below this force is slack


@dataclass(slots=True)
class StanceCommand:
    """Eq. 11's command and its parts (built every millisecond of stance)."""

    velocity: float  # V_stance,cmd, mm/s retraction (Eq. 11)
    feedback: float  # V_FB (Eq. 10)
    feedforward: float  # V_FF (Eq. 12), as subtracted
    feedforward_kinematic: float  # r dtheta_DF/dt (Fig. S7's FF_kin)
    feedforward_stiffness: float  # -(1/K_all) dF_des/dt (Fig. S7's FF_sti)


def admittance_for_phase_margin(
    k_all: float, drive_bandwidth_hz: float, loop_delay_s: float, phase_margin_deg: float
) -> float:
    """B (N s/mm) that gives the force loop of Eq. 10 the phase margin asked for.

    With M = 0 the loop is the gain 1/B, the drive's velocity loop (first order, bandwidth
    ``drive_bandwidth_hz``), the delay, and the cable, which integrates a speed into a force
    through its stiffness::

        L(s) = (K_all / B) * exp(-s T) * w_d / (s + w_d) / s

    Its phase at the crossover ``w_c`` is -90 deg - w_c T - atan(w_c / w_d); the crossover that
    leaves ``phase_margin_deg`` is found by bisection, and B makes |L(j w_c)| = 1.
    """
    if not (k_all > 0.0 and drive_bandwidth_hz > 0.0 and loop_delay_s >= 0.0):
        raise ValueError("stiffness and bandwidth must be positive, the delay not negative")
    if not 0.0 < phase_margin_deg < 90.0:
        raise ValueError("the phase margin must be between 0 and 90 deg")
    w_d = 2.0 * math.pi * drive_bandwidth_hz
    lag_allowed = math.radians(90.0 - phase_margin_deg)
    lo, hi = 0.0, 100.0 * w_d
    for _ in range(100):
        w = 0.5 * (lo + hi)
        if w * loop_delay_s + math.atan(w / w_d) < lag_allowed:
            lo = w
        else:
            hi = w
    w_c = 0.5 * (lo + hi)
    return k_all * w_d / (w_c * math.hypot(w_c, w_d))


class StanceForceController:
    """Eqs. 10-12 for one leg."""

    def __init__(self, params: StanceParams) -> None:
        if params.admittance_b <= 0.0:
            raise ValueError("admittance B must be positive")
        self.params = params
        self._v_fb = 0.0

    def reset(self) -> None:
        """FootContact: a new stance starts from no feedback memory."""
        self._v_fb = 0.0

    def feedback(self, dt: float, force_error: float) -> float:
        """V_FB of Eq. 10."""
        m, b = self.params.admittance_m, self.params.admittance_b
        if m <= 0.0:
            self._v_fb = force_error / b
        else:
            decay = math.exp(-b * dt / m)
            self._v_fb = decay * self._v_fb + (1.0 - decay) * force_error / b
        return self._v_fb

    def step(
        self,
        dt: float,
        f_des: float,
        f_des_rate: float,
        f_meas: float,
        df_rate: float,
        tendon: TendonModel,
        retraction: float | None = None,
        theta_df: float | None = None,
    ) -> StanceCommand:
        v_fb = self.feedback(dt, f_des - f_meas)
        ff_kin = tendon.lever_arm_mm * df_rate * math.pi / 180.0
        ff_sti = -f_des_rate / tendon.k_all
        v_ff = ff_kin + ff_sti  # = tendon.tendon_length_rate(df_rate, f_des_rate), Eq. 12
        if retraction is not None and theta_df is not None:
            v_fb += self.takeup(f_des, f_meas, retraction, theta_df, tendon)
        return StanceCommand(v_fb - v_ff, v_fb, v_ff, ff_kin, ff_sti)

    def takeup(
        self, f_des: float, f_meas: float, retraction: float, theta_df: float, tendon: TendonModel
    ) -> float:
        """Winding-in speed that engages a slack cable.

        Eq. 12 integrates the tendon's length from wherever the cable is; when it is slack (after
        the quasi-slack swing, or when the ankle's foot slap outruns the sensors), the rising
        desired force is lost until the small feedback gain (1/B) has wound the slack in: the
        early-stance error the paper reports. While the cable is close to slack (under
        ``SLACK_FORCE_N``) and that costs more than ``SLACK_FORCE_N`` of the desired force,
        this term drives the retraction towards the tendon model's value for the desired force
        (Eq. 6, with the migration of Eq. 7). A cable that carries force is left to the paper's
        law.
        """
        p = self.params
        if p.takeup_gain <= 0.0 or f_meas >= SLACK_FORCE_N or f_des - f_meas < SLACK_FORCE_N:
            return 0.0
        target = tendon.retraction_for_force(theta_df, f_des)
        return max(0.0, p.takeup_gain * (target - retraction))

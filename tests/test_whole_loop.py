"""The whole loop: the controller's master and the emulated nodes over CANopen on the
in-process engine (``jobs.engine``, what ``exo run --can virtual`` runs), all four activities, on
the nominal emulated device with the controller configured by identification over the bus (as
``exo run`` does). The bars are margins from physics, not the paper's figures (those are for
the experiment reports): a cable that delivered no force would leave an RMSE of the desired
profile's own RMS over the stance (about half the peak in level walking, computed from each
run: ``no_force_rmse_percent``); one that tracks to within half of that has removed three
quarters of the error's energy and is assisting."""

from __future__ import annotations

import dataclasses
import statistics

import numpy as np
import pytest

from firmware_py.config import EMULATED_RIG_CONFIG, load_config, packaged_config
from firmware_py.master.identify import identified_params
from jobs.engine import simulate
from jobs.fault_report import SLACK_LIMIT_N
from jobs.identify import identify_on_rig
from jobs.options import RunOptions

SPEED = {"LW": 1.33, "LR": 2.2, "RA": 1.33, "RD": 1.33}
TRACKING_SHARE_OF_NO_FORCE = 0.5  # of the RMSE a slack cable would leave (see above)
#: the profile in step with the moment; on the extrapolated 10 deg ramp up, Eq. 1 with the
#: gait's ideal events reaches only 0.48 (the maximum dorsiflexion 7 deg of shank before the
#: moment's peak, README), so there the bar is that the profile is in phase at all
MIN_PEARSON_R = {"LW": 0.5, "LR": 0.5, "RA": 0.25, "RD": 0.5}
SETTLED_BY_STRIDE = 11  # the paper: stable values after 9 to 11 gait cycles


def settled_band(steady: float) -> float:
    """How close to its steady value a parameter counts as settled: 1 deg, or 5 % of it for
    the large ones (ramp descent's mu is 38 deg, 24 deg from Table S1's initial 15)."""
    return max(1.0, 0.05 * abs(steady))


BASE = load_config(packaged_config(EMULATED_RIG_CONFIG))


@pytest.fixture(scope="module")
def params():
    """The controller as ``exo run`` configures it: identified on the standing wearer."""
    ident = identify_on_rig(RunOptions(seed=3), BASE)
    assert ident.fault is None, ident.fault
    return identified_params(BASE, ident)


@pytest.fixture(scope="module", params=list(SPEED))
def run(request, params):
    activity = request.param
    opts = RunOptions(activity=activity, speed=SPEED[activity], gait_cycles=24, seed=3)
    return activity, simulate(opts, params)


def no_force_rmse_percent(result, side: str) -> float:
    """The RMSE a cable that delivered nothing would leave: the RMS of the desired force over
    the controller's assisted stances, in percent of the peak desired force A."""
    ctrl = result.ctrl
    stance = ctrl[f"{side}_stance"].astype(bool) & (ctrl[f"{side}_assisting"] > 0.5)
    f_des = ctrl[f"{side}_f_des"][stance]
    return 100.0 * float(np.sqrt(np.mean(f_des**2))) / result.params.amplitude_n


def test_every_activity_is_assisted_without_a_fault(run):
    activity, result = run
    assert result.fault is None
    for side in ("left", "right"):
        strides = [s for s in result.strides(side) if s["assisted"]]
        assert len(strides) >= 15, f"{activity} {side}: {len(strides)} assisted strides"
        rmse = statistics.fmean(s["rmse_percent"] for s in strides)
        bar = TRACKING_SHARE_OF_NO_FORCE * no_force_rmse_percent(result, side)
        assert rmse < bar, f"{activity} {side}: RMSE {rmse:.2f} % (bar {bar:.1f} %)"
        r = statistics.fmean(s["pearson_r"] for s in strides)
        assert r > MIN_PEARSON_R[activity], f"{activity} {side}: r {r:.3f}"


def test_the_cable_stays_slack_outside_assistance(run):
    """Outside the assisted stances (the silent strides, every swing, the end of the walk and
    the shutdown) the rig's cable carries no more than a slack one's 10 N (issue 12), in all
    four activities: the ankle's fast dorsiflexion after toe-off, which the motor cannot
    outrun, finds the cable already paid out, and the drive left free at the end sits beyond
    the taut point of the walk's most dorsiflexed ankle."""
    activity, result = run
    walking = result.ctrl["t"] >= RunOptions().stand_s  # pretension is over
    for side in ("left", "right"):
        no_force_wanted = walking & (result.ctrl[f"{side}_f_des"] <= 0.0)
        peak = float(result.truth[f"{side}_force"][no_force_wanted].max())
        assert peak <= SLACK_LIMIT_N, f"{activity} {side}: {peak:.1f} N"


def test_profile_parameters_settle_within_eleven_strides(run):
    activity, result = run
    for side in ("left", "right"):
        # the strides after the last assisted stance are the shutdown's: with the cable
        # released the ankle no longer yields at push-off and its maximum dorsiflexion moves
        # (physics, not the estimator)
        assisting = result.ctrl[f"{side}_assisting"] > 0.5
        last_assist = float(result.ctrl["t"][assisting][-1])
        strides = [
            s for s in result.exo.legs[side].tracker.strides if s.t_foot_contact < last_assist
        ]
        assert len(strides) > SETTLED_BY_STRIDE + 5
        travel = 0.0
        for name in ("mu", "sigma1", "sigma2"):
            values = np.array([getattr(s.profile, name) for s in strides])
            settled = values[SETTLED_BY_STRIDE + 1 :]
            steady, spread = float(np.median(settled)), float(np.std(settled))
            label = f"{activity} {side} {name}: {np.round(values, 2)} (steady {steady:.2f})"
            # settled: it no longer drifts (its scatter is within the band), and from the
            # eleventh stride on no estimate leaves the band or three times that scatter,
            # which the stride-to-stride spread of the gait itself sets (Eq. 3 follows each
            # stride's maximum dorsiflexion with gain 0.3; the walks' spread 1-1.5 deg of it)
            assert spread <= settled_band(steady), label
            from_eleventh = np.abs(values[SETTLED_BY_STRIDE - 1 :] - steady)
            assert from_eleventh.max() <= max(settled_band(steady), 3.0 * spread), label
            travel = max(travel, abs(values[0] - steady))
        assert travel > 2.0, "the profile never left Table S1's initial values"


def test_table_s1_feedback_gain_tracks_worse_than_the_identified_one(params):
    """Table S1's B read as N s/mm (a 0.8 rad/s force loop) runs safely but leaves most of the
    tracking to the feedforward: the reason B comes from the identified device."""
    literal = dataclasses.replace(
        params, stance=dataclasses.replace(params.stance, admittance_b=15.7)
    )
    opts = RunOptions(activity="LW", speed=1.33, gait_cycles=14, seed=3)
    rmse = {}
    for label, chosen in (("table_s1", literal), ("identified", params)):
        result = simulate(opts, chosen)
        assert result.fault is None
        strides = [s for s in result.strides("left") if s["assisted"]]
        rmse[label] = statistics.fmean(s["rmse_percent"] for s in strides)
    assert rmse["identified"] < rmse["table_s1"], rmse


@pytest.mark.parametrize("activity", ["LW", "RD"])
def test_slow_speed_changes_keep_every_stance_and_a_steady_profile(activity, params):
    """Fig. S8's protocol (the belt to half speed at 0.5 m/s^2 and back): every FootOff falls
    at a true toe-off (slow descent's foot slap ends no stance early) and mu follows the gait
    without jumps (the assistance's ankle yield does not move the maximum dorsiflexion onto the
    loading-response bump)."""
    opts = RunOptions(activity=activity, speed=1.33, gait_cycles=30, perturb="slow", seed=0)
    result = simulate(opts, params)
    assert result.fault is None
    assert any(kind == "slow_down" for _, kind, _ in result.rig.treadmill.events)
    toe_offs = result.truth["left_foot_offs"]
    strides = result.exo.legs["left"].tracker.strides
    assert len(strides) >= 28
    for s in strides:
        assert np.min(np.abs(toe_offs - s.t_foot_off)) < 0.1, f"FootOff at {s.t_foot_off:.2f} s"
    mu = np.array([s.profile.mu for s in strides[SETTLED_BY_STRIDE:]])
    assert np.max(np.abs(mu - np.median(mu))) < 4.0, np.round(mu, 1)

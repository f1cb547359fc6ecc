"""Issue 14's scorer: its measures on made-up events and profiles, then its run on every
recording of ../shared/gait (skipped without it)."""

from __future__ import annotations

import numpy as np
import pytest

from hil.gait_data import shared_gait_dir
from jobs import replay_score
from jobs.replay_score import _event_errors, _profile_r

STRIKES = np.arange(0.0, 12.0, 1.0)  # a stride a second


def test_event_errors_are_in_percent_of_the_stride_one_to_one():
    truth = STRIKES + 0.6  # toe-offs
    late = truth + 0.02  # 20 ms late: 2 % of a 1 s stride
    errors, missed, extra = _event_errors(late, truth, STRIKES, scored_from=STRIKES[2])
    assert missed == extra == 0 and errors == pytest.approx([2.0] * len(errors))
    assert len(errors) == len(truth[(truth >= 2.0 - 1 / 3) & (truth <= 11.0 - 1 / 3)])
    dropped = np.delete(late, 5)  # one toe-off not found, one found twice
    doubled = np.sort(np.append(dropped, late[7] + 0.05))
    _, missed, extra = _event_errors(doubled, truth, STRIKES, scored_from=STRIKES[2])
    assert (missed, extra) == (1, 1)


def test_profile_r_over_the_true_stance_only():
    walk = (
        replay_score.walk_of(replay_score.recordings()[0]) if shared_gait_dir().exists() else None
    )
    if walk is None:
        pytest.skip(f"no gait data at {shared_gait_dir()} (../shared is absent)")
    stance = np.zeros_like(walk.time, dtype=bool)
    for hs, fo in zip(walk.heel_strikes, walk.foot_offs, strict=False):
        stance |= (walk.time >= hs) & (walk.time < fo)
    # a profile that is the moment itself in stance, and anything at all in swing
    samples = [
        {"t": t, "f_des_normalized": m if s else 5.0}
        for t, m, s in zip(walk.time, walk.ankle_moment, stance, strict=True)
    ]
    r = _profile_r(samples, walk)
    assert len(r) == len(walk.foot_offs) - (replay_score.PROFILE_FROM_STRIDE - 1)
    assert min(r) > 0.999


def test_every_recording_is_scored_with_no_missed_or_extra_stride():
    if not shared_gait_dir().exists():
        pytest.skip(f"no gait data at {shared_gait_dir()} (../shared is absent)")
    scores = replay_score.score_all()
    assert len(scores) == 10 and {s.activity for s in scores} == {"LW", "LR", "RA", "RD"}
    for s in scores:
        assert s.missed == 0 and s.extra == 0, s.as_dict()
        # every measure defined, and an event error below a quarter of a stride
        assert max(s.contact_gc, s.foot_off_gc) < 25.0 and s.peak_deg < 45.0, s.as_dict()
        assert -1.0 <= s.profile_r <= 1.0, s.as_dict()


def test_the_refined_events_find_the_same_strides_within_two_percent():
    """Issue 14's events bar for the refined estimator on every recording: the same strides
    as the paper's detector (none missed, none extra), each event within 2 % of the stride of
    the force plate's (the median; physics: a 100 Hz IMU resolves 1 % of a 1 s stride)."""
    if not shared_gait_dir().exists():
        pytest.skip(f"no gait data at {shared_gait_dir()} (../shared is absent)")
    import dataclasses

    from firmware_py.params import ControllerParams, EstimatorParams

    refined = dataclasses.replace(ControllerParams(), estimator=EstimatorParams("refined"))
    for cycle in replay_score.recordings():
        s = replay_score.score(cycle, refined, "refined")
        assert s.missed == 0 and s.extra == 0, s.as_dict()
        assert s.contact_gc < 2.0 and s.foot_off_gc < 2.0, s.as_dict()


def test_the_refined_profile_follows_the_moment_at_least_as_well_as_the_papers():
    """Its claim in the README, guarded: r of the refined estimator not below the paper's on
    any recording (a margin of 0.02 for the noise's draw)."""
    if not shared_gait_dir().exists():
        pytest.skip(f"no gait data at {shared_gait_dir()} (../shared is absent)")
    import dataclasses

    from firmware_py.params import ControllerParams, EstimatorParams

    refined = dataclasses.replace(ControllerParams(), estimator=EstimatorParams("refined"))
    for cycle in replay_score.recordings():
        paper, ours = replay_score.score(cycle), replay_score.score(cycle, refined, "refined")
        assert ours.profile_r >= paper.profile_r - 0.02, (paper.as_dict(), ours.as_dict())

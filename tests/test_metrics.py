"""``jobs.metrics``: a run's per-stride figures from its controller and ground-truth logs."""

from __future__ import annotations

import numpy as np

from jobs.metrics import format_report, leg_strides, summarize

LIMIT = 500.0


def _logs(at_limit_s: float) -> tuple[dict, dict, list[dict]]:
    """Two strides of 1 s (stance 0.6 s) sampled at 1 kHz; the drive commanded at its limit
    for ``at_limit_s`` of each stance, at half the limit otherwise."""
    t = np.arange(0.0, 2.5, 0.001)
    phase = np.mod(t, 1.0)
    stance = phase < 0.6
    command = np.where(stance & (phase < at_limit_s), -LIMIT, -LIMIT / 2)
    profile = np.where(stance, 50.0 * np.sin(np.pi * phase / 0.6), 0.0)
    ctrl = {
        "t": t,
        "left_f_des": profile,
        "left_force": profile + 2.0,
        "left_stance": stance.astype(float),
        "left_assisting": np.ones_like(t),
        "left_velocity": command,
    }
    truth = {
        "t": t,
        "left_moment": profile / 50.0,
        "left_shank": 40.0 * phase - 10.0,
        "left_heel_strikes": np.array([0.0, 1.0, 2.0]),
        "left_foot_offs": np.array([0.6, 1.6]),
    }
    strides = [{"t_foot_contact": a, "mu": 10.0, "sigma1": 8.0, "sigma2": 4.0} for a in (0, 1)]
    return ctrl, truth, strides


def test_speed_limited_share_counts_the_stance_at_the_command_limit():
    ctrl, truth, strides = _logs(at_limit_s=0.15)
    legs = leg_strides(ctrl, truth, strides, "left", 100.0, 10, LIMIT)
    assert [s["assisted"] for s in legs] == [True, True]
    for s in legs:
        assert abs(s["speed_limited_percent"] - 25.0) < 0.5  # 0.15 of a 0.6 s stance
        assert abs(s["rmse_percent"] - 2.0) < 1e-9  # 2 N off over a 100 N amplitude
    summary = summarize(legs)
    assert abs(summary["mean"]["speed_limited_percent"] - 25.0) < 0.5
    metrics = {
        "strides": legs,
        "left_summary": summary,
        "right_summary": summarize([]),
        "controller_config": "c.toml",
        "admittance_b": 0.2,
        "imu_angle_correction": 0.6,
        "simulated_s": 2.5,
        "wall_s": 1.0,
        "real_time_ratio": 2.5,
        "loop_wall_s": 0.9,
        "loop_real_time_ratio": 2.8,
        "transport": "memory",
        "fault": None,
    }
    assert "drive at its speed limit 25." in format_report(metrics)


def test_without_a_limit_no_share_is_claimed():
    ctrl, truth, strides = _logs(at_limit_s=0.15)
    legs = leg_strides(ctrl, truth, strides, "left", 100.0, 10)
    assert all(s["speed_limited_percent"] is None for s in legs)
    assert summarize(legs)["mean"]["speed_limited_percent"] is None

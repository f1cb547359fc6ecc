"""Per-stride figures of a run, from the controller's log and the rig's ground truth.

Per stride (force-plate heel strike to heel strike of the emulated person), as the paper's
session 1 and 2 report them:

* ``rmse_percent``: RMSE of measured against desired cable force over the controller's stance,
  in percent of the peak desired force A (assisted strides only);
* ``mu``, ``sigma1``, ``sigma2``: the profile in force during the stride;
* ``pearson_r``: correlation over the true stance of the shank-angle profile (Eq. 1 at the true
  shank angle, with the parameters in force) with the emulated biological ankle moment;
* ``r_desired`` and ``r_delivered`` (assisted strides): the same correlation for the profile the
  controller computed from its own IMU angles (its desired force, as it ran) and for the force
  the load cell measured. The paper's 0.92 (session 2, Fig. 7) compares "the mechanical force
  profiles" the controller generated with the biological moment: ``r_desired`` is the closest
  reading; ``pearson_r`` is that profile without the IMUs' errors, ``r_delivered`` what the
  wearer got.
"""

from __future__ import annotations

import numpy as np

from firmware_py.core.profile import GaussianProfile, desired_force


def _nearest_stride(strides: list[dict], t: float, tolerance: float = 0.2) -> dict | None:
    best = min(strides, key=lambda s: abs(s["t_foot_contact"] - t), default=None)
    if best is None or abs(best["t_foot_contact"] - t) > tolerance:
        return None
    return best


def leg_strides(
    ctrl: dict[str, np.ndarray],
    truth: dict[str, np.ndarray],
    strides: list[dict],
    side: str,
    amplitude: float,
    max_strides: int,
    max_speed_mm_s: float | None = None,
) -> list[dict]:
    """Per true stride: tracking, profile and r; with ``max_speed_mm_s`` (the command's
    saturation) also the share of the controlled stance with the drive commanded at it, the
    part of an error no gain can remove (the cable cannot be wound in faster)."""
    t = ctrl["t"]
    command = ctrl.get(f"{side}_velocity")
    f_des, force = ctrl[f"{side}_f_des"], ctrl[f"{side}_force"]
    stance, assisting = ctrl[f"{side}_stance"].astype(bool), ctrl[f"{side}_assisting"]
    tt, moment, shank = truth["t"], truth[f"{side}_moment"], truth[f"{side}_shank"]
    strikes, offs = truth[f"{side}_heel_strikes"], truth[f"{side}_foot_offs"]
    out = []
    for k in range(min(len(strikes) - 1, max_strides)):
        a, b = float(strikes[k]), float(strikes[k + 1])
        fo = offs[(offs > a) & (offs < b)]
        record = _nearest_stride(strides, a)
        if not len(fo) or record is None or b > t[-1]:
            continue
        in_stride = (t >= a) & (t < b)
        controlled = in_stride & stance
        true_stance = (t >= a) & (t <= fo[0])
        assisted = bool(controlled.any() and np.mean(assisting[true_stance]) > 0.99)
        rmse = speed_limited = None
        if assisted:
            err = force[controlled] - f_des[controlled]
            rmse = 100.0 * float(np.sqrt(np.mean(err**2))) / amplitude
            if max_speed_mm_s is not None and command is not None:
                at_limit = np.abs(command[controlled]) >= max_speed_mm_s - 1e-6
                speed_limited = 100.0 * float(np.mean(at_limit))
        profile = GaussianProfile(record["mu"], record["sigma1"], record["sigma2"])
        truth_stance = (tt >= a) & (tt <= fo[0])
        curve = [desired_force(th, 1.0, profile) for th in shank[truth_stance]]
        r = _pearson(curve, moment[truth_stance])
        r_desired = r_delivered = None
        if assisted:
            moment_at_ctrl = np.interp(t[true_stance], tt, moment)
            r_desired = _pearson(f_des[true_stance], moment_at_ctrl)
            r_delivered = _pearson(force[true_stance], moment_at_ctrl)
        out.append(
            {
                "t_foot_contact": a,
                "t_foot_off": float(fo[0]),  # the true stance's end (force plates)
                "duration": b - a,
                "assisted": assisted,
                "rmse_percent": rmse,
                "speed_limited_percent": speed_limited,
                "mu": profile.mu,
                "sigma1": profile.sigma1,
                "sigma2": profile.sigma2,
                "pearson_r": r,
                "r_desired": r_desired,
                "r_delivered": r_delivered,
                "perturbation": _perturbation(truth, a, b),
            }
        )
    return out


def _pearson(a: np.ndarray | list[float], b: np.ndarray) -> float:
    """Pearson's r; 0 where either side is constant (no shape to correlate)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if len(a) < 3 or np.ptp(a) == 0.0 or np.ptp(b) == 0.0:
        return 0.0
    return float(np.corrcoef(a, b)[0, 1])


def _over_strides(strides: list[dict], key: str, reduce) -> float | None:
    """``reduce`` (mean, sd) of ``key`` over the strides that have it (None: none has)."""
    values = [s[key] for s in strides if s.get(key) is not None]
    return float(reduce(values)) if values else None


def summarize(strides: list[dict]) -> dict:
    assisted = [s for s in strides if s["assisted"]]
    keys = (
        "rmse_percent",
        "mu",
        "sigma1",
        "sigma2",
        "pearson_r",
        "r_desired",
        "r_delivered",
        "duration",
        "speed_limited_percent",
    )
    if not assisted:
        return {"assisted_strides": 0, "mean": {}, "sd": {}}
    return {
        "assisted_strides": len(assisted),
        "mean": {k: _over_strides(assisted, k, np.mean) for k in keys},
        "sd": {k: _over_strides(assisted, k, np.std) for k in keys},
    }


def _perturbation(truth: dict[str, np.ndarray], a: float, b: float) -> str | None:
    """The belt perturbation that started within [a, b), if any."""
    times = truth.get("perturbation_t", np.array([]))
    kinds = truth.get("perturbation_kind", np.array([]))
    for t, kind in zip(times, kinds, strict=False):
        if a <= t < b:
            return str(kind)
    return None


def format_faults(metrics: dict) -> list[str]:
    """One line per injected fault (``jobs.fault_report``)."""
    lines = []
    for f in metrics.get("faults") or []:
        detected = "never" if f["detection_ms"] is None else f"{f['detection_ms']:.0f} ms"
        safe = "never" if f["safe_ms"] is None else f"{f['safe_ms']:.0f} ms"
        slack = f", slack window peak {f['slack_peak_n']:.1f} N" if "slack_peak_n" in f else ""
        lines.append(
            f"fault {f['name']} ({f['reaction']}): detected {detected}, safe {safe} after its "
            f"effect at {f['effect_at']:.3f} s; peak force after {f['peak_force_after_n']:.1f}"
            f" N{slack}; {'met' if f['met'] else 'NOT met'}"
        )
    return lines


def _speed_limited(mean: dict) -> str:
    share = mean.get("speed_limited_percent")
    return "" if share is None else f"; drive at its speed limit {share:.1f} % of the stance"


def format_report(metrics: dict) -> str:
    if "strides" not in metrics:  # a killed controller left no log of its own
        return "\n".join([*format_faults(metrics), f"fault: {metrics['fault']}"])
    lines = [
        f"{'stride':>6s} {'t_FC s':>8s} {'T s':>6s} {'assist':>6s} {'RMSE %':>7s} "
        f"{'mu':>6s} {'sigma1':>6s} {'sigma2':>6s} {'r':>6s}  belt"
    ]
    for i, s in enumerate(metrics["strides"], start=1):
        rmse = f"{s['rmse_percent']:7.2f}" if s["rmse_percent"] is not None else f"{'-':>7s}"
        lines.append(
            f"{i:6d} {s['t_foot_contact']:8.3f} {s['duration']:6.3f} "
            f"{'yes' if s['assisted'] else 'no':>6s} {rmse} {s['mu']:6.2f} "
            f"{s['sigma1']:6.2f} {s['sigma2']:6.2f} {s['pearson_r']:6.3f}"
            f"  {s.get('perturbation') or ''}"
        )
    lines.append("")
    for side in ("left", "right"):
        summary = metrics[f"{side}_summary"]
        m, sd = summary["mean"], summary["sd"]
        if m:
            lines.append(
                f"{side} leg, {summary['assisted_strides']} assisted strides: RMSE "
                f"{m['rmse_percent']:.2f} +- {sd['rmse_percent']:.2f} % of the peak "
                f"desired force; r {m['pearson_r']:.3f}; mu {m['mu']:.2f}, sigma1 "
                f"{m['sigma1']:.2f}, sigma2 {m['sigma2']:.2f} deg{_speed_limited(m)}"
            )
    lines.append(
        f"controller: {metrics['controller_config']} (B {metrics['admittance_b']:g} N s/mm, "
        f"IMU angle correction {metrics['imu_angle_correction']:g}, estimator "
        f"{metrics.get('estimator', 'paper')})"
    )
    lines.append(
        f"{metrics['simulated_s']:.1f} s simulated in {metrics['wall_s']:.1f} s "
        f"({metrics['real_time_ratio']:.2f}x real time; the SYNC loop alone "
        f"{metrics['loop_wall_s']:.1f} s, {metrics['loop_real_time_ratio'] or 0:.2f}x) over "
        f"{metrics['transport']}; fault: {metrics['fault']}"
    )
    timing = metrics.get("timing") or {}
    if metrics.get("realtime") and timing.get("cycles"):
        lines.append(
            f"real time: {timing['cycles']} SYNC periods, median {timing['period_median_us']:.0f}"
            f" us, p99 {timing['period_p99_us']:.0f} us, jitter {timing['jitter_us']:.0f} us, "
            f"{timing['missed_deadlines']} missed deadlines (a period over 1.5 ms), "
            f"{timing.get('stale_feedback_cycles', 0)} cycles on the previous SYNC's feedback"
        )
    return "\n".join([*lines, *format_faults(metrics)])

"""Session 2 as Data File S3 runs it: the protocol program's rules, and a short bout."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from hil.plant import data_file_s3 as s3
from jobs.experiments.session2 import format_report, run_session2, write_outputs


def test_four_distinct_non_adjacent_cycles_from_ten_to_sixty_the_first_two_forward():
    for seed in range(200):
        forward, backward = s3.draw_cycles(np.random.default_rng(seed))
        cycles = sorted(forward + backward)
        assert len(set(cycles)) == 4 and cycles[0] >= 10 and cycles[-1] <= 60
        assert all(b - a > 1 for a, b in itertools.pairwise(cycles)), cycles
        # randi's first two draws are PBCyclesUP: the same generator draws them first
        rng = np.random.default_rng(seed)
        while True:
            drawn = [int(c) for c in rng.integers(10, 61, size=4)]
            if sorted(drawn) == cycles:
                break
        assert forward == sorted(drawn[:2]) and backward == sorted(drawn[2:])
    with pytest.raises(ValueError):
        s3.draw_cycles(np.random.default_rng(0), last=14)


def test_speed_profile_is_tm_speed_profile_design():
    """[v, 1.8 v, v] over [0.15 T, 0.2, 0.2] at 200 Hz, T = 1.1 s: 33 samples at v, 20 up to
    the extreme, 20 back, 40 at v."""
    p = s3.speed_profile(1.2, 2.16, 1.1)
    assert len(p) == 33 + 20 + 20 + 40
    assert np.all(p[:33] == 1.2) and p[33 + 19] == pytest.approx(2.16)
    assert np.diff(p[33:53]) == pytest.approx(np.full(19, 0.048))  # 0.96 m/s in 0.1 s
    assert p[72] == pytest.approx(1.2) and np.all(p[73:] == 1.2)


def _belt(program: s3.Session2Program, period: float, cycles: int, dt: float = 0.001):
    t, out, signals = 0.0, [], []
    next_signal = 0.5
    while t < cycles * period + 1.0:
        if t >= next_signal - 1e-9:
            program.stance_signal(t)
            signals.append(t)
            next_signal += period
        out.append((t, program.step(t, dt)))
        t = round(t + dt, 6)
    return np.array(out), signals


def test_the_belt_moves_at_fifteen_percent_of_the_previous_period_for_two_tenths():
    """Commands 0.12 s ahead and a treadmill 0.12 s late: the belt leaves its speed 15 % of
    the previous period after the signal (within a command period), peaks 0.1 s later at
    +-80 %, is back 0.2 s after the onset, and never accelerates above 25 m/s^2."""
    period = 1.1
    program = s3.Session2Program(1.2, forward=[12], backward=[15])
    belt, signals = _belt(program, period, 17)
    t, v = belt[:, 0], belt[:, 1]
    for cycle, extreme in ((12, 2.16), (15, 0.24)):
        signal = signals[cycle - 2]  # the first signal starts cycle 2
        onset = signal + 0.15 * period
        window = (t > signal) & (t < signal + 0.8)
        moving = t[window][np.abs(v[window] - 1.2) > 1e-6]
        assert moving[0] == pytest.approx(onset, abs=0.007)
        assert moving[-1] == pytest.approx(onset + 0.2, abs=0.007)
        peak = t[window][np.argmax(np.abs(v[window] - 1.2))]
        assert peak == pytest.approx(onset + 0.1, abs=0.007)
        assert np.max(np.abs(v[window] - 1.2)) == pytest.approx(abs(extreme - 1.2), abs=0.01)
    assert np.max(np.abs(np.diff(v))) <= 25.0 * 0.001 + 1e-9
    assert [(kind, c) for _, kind, c in program.events] == [("forward", 12), ("backward", 15)]


def test_short_session2_bout(tmp_path):
    report = run_session2(tmp_path, activities=("LW",), gait_cycles=24, workers=1)
    row = report["activities"]["LW"]
    assert row["fault"] is None
    kinds = sorted(p["kind"] for p in row["perturbations"])
    assert kinds == ["backward", "backward", "forward", "forward"]
    for kind in ("forward", "backward"):
        assert 1 <= len(row[kind]["r_shank"]) <= 2  # the perturbed left cycles, assisted
    assert len(row["unperturbed"]["r_shank"]) >= 10
    # the profile is in step with the moment in every cycle (margin: in phase at all)
    assert all(r > 0.5 for kind in ("forward", "backward") for r in row[kind]["r_shank"])
    # the time-based baseline, one r per cycle beside the shank-angle one; in step with the
    # moment when a cycle is as long as the ones before it (margin: clearly positive)
    for kind in ("forward", "backward", "unperturbed"):
        assert len(row[kind]["r_time"]) == len(row[kind]["r_shank"])
    assert np.mean(row["unperturbed"]["r_time"]) > 0.5
    assert report["time_based"]["LW"].startswith("Zhang et al. 2017")
    write_outputs(report, tmp_path)
    assert (tmp_path / "fig7_LW.png").stat().st_size > 10_000
    assert json.loads((tmp_path / "metrics.json").read_text())["activities"]["LW"]["legs"]
    text = format_report(report)
    assert "| LW |" in text and "Time-based profile" in text


def test_all_runs_the_three_studies_into_their_folders(tmp_path, monkeypatch):
    """``exo experiment all``: each study's handler with its own folder, in order."""
    from firmware_py import cli

    seen = []

    def fake(study):
        def handler(args):
            seen.append((study, args.out))
            args.out.mkdir(parents=True)
            (args.out / "report.md").write_text(f"# {study}")
            return 0

        return handler

    for name in ("session1", "session2", "speed_change"):
        monkeypatch.setattr(cli, f"cmd_experiment_{name}", fake(name))
    assert cli.main(["experiment", "all", "--out", str(tmp_path)]) == 0
    assert [s for s, _ in seen] == ["session1", "session2", "speed_change"]
    assert seen[2][1] == tmp_path / "speed-change"
    joined = (tmp_path / "report.md").read_text()
    assert joined.count("# ") == 4 and "needs people" in joined

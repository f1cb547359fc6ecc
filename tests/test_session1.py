"""``exo experiment session1``: the settling rule, and a short bout of the protocol."""

from __future__ import annotations

import json

import pytest

from firmware_py.cli import build_parser, walk_speed
from jobs.experiments.protocols import SESSION1, session1_speed
from jobs.experiments.session1 import (
    format_report,
    run_session1,
    scored_after_settling,
    settle_cycle,
    write_outputs,
)


def _strides(mu: list[float], assisted_from: int = 6) -> list[dict]:
    return [
        {"mu": m, "sigma1": 10.0, "sigma2": 5.0, "assisted": k + 1 >= assisted_from}
        for k, m in enumerate(mu)
    ]


def test_settling_is_the_first_of_ten_cycles_inside_the_band():
    """mu climbs from 15 deg to about 24, then wobbles by 0.3: settled at the first cycle
    within 1.2 deg (5 % of 24) of the steady value for ten cycles running."""
    climb = [15.0, 17.0, 19.0, 21.0, 22.0, 23.5]  # cycles 1-6: 22 is 2 deg off, 23.5 inside
    steady = [24.0 + (0.3 if k % 2 else -0.3) for k in range(30)]
    strides = _strides(climb + steady + [30.0])  # the last one is the shutdown's, left out
    assert settle_cycle(strides) == 6
    # an excursion within those ten cycles moves the settling past it; a late one does not
    early = climb + steady[:3] + [27.0] + steady[3:] + [24.0]  # at cycle 10
    assert settle_cycle(_strides(early)) == 11
    late = climb + steady[:15] + [27.0] + steady[15:] + [24.0]  # at cycle 22
    assert settle_cycle(_strides(late)) == 6
    assert settle_cycle(_strides(climb)) is None  # too short to tell


def test_scored_cycles_are_the_ten_assisted_ones_from_settling():
    strides = _strides([20.0] * 40, assisted_from=6)
    for k, s in enumerate(strides):
        s["index"] = k + 1
    assert [s["index"] for s in scored_after_settling(strides, 3)] == list(range(6, 16))
    assert [s["index"] for s in scored_after_settling(strides, 12)] == list(range(12, 22))


def test_run_takes_the_session1_speed_of_its_activity():
    parser = build_parser()
    for activity, protocol in SESSION1.items():
        args = parser.parse_args(["run", "--activity", activity])
        assert walk_speed(args) == protocol.speed == session1_speed(activity)
    assert walk_speed(parser.parse_args(["run", "--activity", "LR", "--speed", "1.5"])) == 1.5


def test_short_session1_bout(tmp_path):
    report = run_session1(tmp_path, duration_s=45.0, activities=("LW",), workers=1)
    row = report["activities"]["LW"]
    assert row["fault"] is None and row["speed"] == 1.33
    assert row["gait_cycles"] == pytest.approx(45.0 / 1.08, abs=2)
    for side in ("left", "right"):
        leg = row["legs"][side]
        assert leg["settle_cycles"] is not None and 6 <= leg["settle_cycles"] <= 20
        assert leg["scored_cycles"] == 10
        # assisting: well under the ~50 % a slack cable would leave in level walking
        assert 0.0 < leg["rmse_percent_mean"] < 25.0
    assert report["identification"]["identified"]["k_all_n_per_mm"] > 0
    assert report["estimator"] == "paper"  # the default, named in the report
    write_outputs(report, tmp_path)
    assert (tmp_path / "fig6_LW.png").stat().st_size > 10_000
    assert (tmp_path / "parameters.png").is_file()
    assert json.loads((tmp_path / "metrics.json").read_text())["activities"]["LW"]["legs"]
    assert "| LW | 1.33 m/s" in format_report(report)

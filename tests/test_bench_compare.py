"""``tools/bench_compare.py``: the paired table and its input checks (the benches themselves
are benchmarks, run by hand)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

TOOL = Path(__file__).resolve().parents[1] / "tools" / "bench_compare.py"
spec = importlib.util.spec_from_file_location("bench_compare", TOOL)
bench_compare = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bench_compare)


def test_table_gives_each_round_and_the_median_ratio(capsys):
    runs = {
        "old": [{"lockstep_rtf_inprocess": 10.0, "core_step_us_median": 14.0}] * 2,
        "new": [
            {"lockstep_rtf_inprocess": 8.0, "core_step_us_median": 17.5},
            {"lockstep_rtf_inprocess": 9.0, "core_step_us_median": 16.8},
        ],
    }
    bench_compare.print_table("3f15842", "HEAD", runs)
    out = capsys.readouterr().out
    speed = next(line for line in out.splitlines() if line.startswith("one process (x"))
    assert "10.00, 10.00" in speed and "8.00, 9.00" in speed
    assert speed.split()[-1] == "0.850"  # the median of 0.8 and 0.9
    core = next(line for line in out.splitlines() if line.startswith("control core"))
    assert core.split()[-1] == "1.225"  # median of 1.25 and 1.2
    assert "over the hub" not in out  # not measured: left out, not shown as zero


def test_a_revision_that_is_not_a_commit_is_refused():
    done = subprocess.run(
        [sys.executable, str(TOOL), "no-such-revision", "HEAD", "--rounds", "1"],
        capture_output=True,
        text=True,
    )
    assert done.returncode != 0
    assert "'no-such-revision' is not a commit" in done.stderr


@pytest.mark.parametrize("flag", ["--rounds", "--gait-cycles"])
def test_counts_below_one_are_refused(flag):
    done = subprocess.run(
        [sys.executable, str(TOOL), "HEAD", "HEAD", flag, "0"], capture_output=True, text=True
    )
    assert done.returncode == 2
    assert "at least 1" in done.stderr

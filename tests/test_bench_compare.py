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


def test_instructions_per_sync_is_the_walk_between_the_two_runs(monkeypatch):
    """The start (imports, boot, standing) is in both runs and cancels: what is left is the
    longer run's extra instructions over its extra SYNCs."""
    runs = {2: (9_000_000_000, 9_000), 6: (12_000_000_000, 13_000)}
    monkeypatch.setattr(bench_compare, "instructions", lambda tree, cycles: runs[cycles])
    figures = bench_compare.instructions_per_sync(Path("."))
    assert figures["instructions_per_sync"] == 750_000.0


def test_valgrinds_count_is_read_from_its_summary(monkeypatch, tmp_path):
    summary = "==4242== \n==4242== I   refs:      6,955,195,029\n"

    class Done:
        returncode, stdout, stderr = 0, "7098\n", summary

    monkeypatch.setattr(bench_compare.subprocess, "run", lambda *a, **k: Done())
    assert bench_compare.instructions(tmp_path, 1) == (6_955_195_029, 7098)


def test_counting_without_valgrind_says_what_is_missing(monkeypatch, tmp_path):
    def missing(*args, **kwargs):
        raise FileNotFoundError("valgrind")

    monkeypatch.setattr(bench_compare.subprocess, "run", missing)
    with pytest.raises(SystemExit, match="needs valgrind"):
        bench_compare.instructions(tmp_path, 1)

"""Two revisions' engine speed, measured paired: ``exo bench`` on each, alternated.

    python tools/bench_compare.py OLD NEW [--rounds 2] [--no-hub] [--gait-cycles 30]
    python tools/bench_compare.py OLD NEW --instructions


This machine's speed moves by a fifth from hour to hour, so two ``exo bench`` figures taken
at different times say little about a change. Here each revision is checked out in a git
worktree of its own (``git worktree add --detach``, removed at the end) and their benches
run one after the other, OLD NEW OLD NEW ... (``--rounds`` pairs), each ``exo bench --json
--repeat 1`` run from its own tree with the same Python environment. Prints one row per
figure: each round's values for both, and the median of NEW / OLD over the rounds (> 1:
NEW is faster for a speed, slower for a time). Both revisions must have ``exo bench``.

``--instructions`` counts instead of timing: the CPU instructions of a lock-step run under
valgrind (``cachegrind``, no cache simulation; ``apt install valgrind``), per SYNC of the walk:
two runs per revision, of 2 and 6 gait cycles, and the difference between them over the
difference of their SYNCs, so that the start (imports, boot, standing) cancels. The count is
the same run after run and whatever else the machine is doing, so one round settles what the
timed benches cannot on a busy host; it weighs every instruction alike, which for an
interpreter's work is close to its time. A benchmark, not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FIGURES = (  # (key, what, unit)
    ("lockstep_rtf_inprocess", "one process", "x real time"),
    ("lockstep_rtf_inprocess_loop", "one process, the SYNC loop", "x real time"),
    ("lockstep_rtf_hub", "over the hub", "x real time"),
    ("lockstep_rtf_hub_loop", "over the hub, the SYNC loop", "x real time"),
    ("hub_frames_per_s", "frames through the hub", "/s"),
    ("core_step_us_median", "control core per cycle", "us"),
    ("plant_step_us_median", "plant per cycle", "us"),
    ("instructions_per_sync", "instructions per SYNC of the walk", "valgrind"),
)


def resolve(rev: str) -> str:
    done = subprocess.run(
        ["git", "rev-parse", "--verify", f"{rev}^{{commit}}"],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    if done.returncode != 0:
        raise SystemExit(f"bench_compare: {rev!r} is not a commit of {REPO}")
    return done.stdout.strip()


def bench(tree: Path, hub: bool, gait_cycles: int) -> dict:
    command = [sys.executable, "-m", "firmware_py.cli", "bench", "--json", "--repeat", "1"]
    command += ["--gait-cycles", str(gait_cycles)] + ([] if hub else ["--no-hub"])
    env = {**os.environ, "PYTHONPATH": str(tree)}  # the tree's code, not the installed one
    done = subprocess.run(command, cwd=tree, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"bench_compare: exo bench failed in {tree}:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout)


#: a lock-step run of the tree's engine, with its bus log; prints the SYNCs it sent
RUN = """
import sys, tempfile
from pathlib import Path
from jobs.engine import run_engine
from jobs.options import RunOptions, controller_params, make_rig
opts = RunOptions(gait_cycles=int(sys.argv[1]))
rig = make_rig(opts)
with tempfile.TemporaryDirectory() as tmp:
    run = run_engine(rig, controller_params(opts), rig.end_s, log_path=Path(tmp) / "bus.log")
print(run.master.sync_count)
"""
INSTRUCTION_CYCLES = (2, 6)  # the two runs' gait cycles: their difference is the walk measured
_REFS = re.compile(r"I\s+refs:\s+([\d,]+)")


def instructions(tree: Path, gait_cycles: int) -> tuple[int, int]:
    """(instructions, SYNCs) of one lock-step run of ``gait_cycles`` from ``tree``."""
    command = ["valgrind", "--tool=cachegrind", "--cache-sim=no"]
    command += ["--cachegrind-out-file=/dev/null", sys.executable, "-c", RUN, str(gait_cycles)]
    # one hash seed: with a random one, set and dict layouts move the count by about 1 %.
    # One BLAS thread: numpy's OpenBLAS workers spin a while after each call (the gait
    # model's tables are matrix products), valgrind counts their spinning as the run's, and
    # it moved the count by about 1 % from run to run (18,000 instructions a SYNC in one)
    env = {**os.environ, "PYTHONPATH": str(tree), "PYTHONHASHSEED": "0"}
    env["OPENBLAS_NUM_THREADS"] = "1"
    try:
        done = subprocess.run(command, cwd=tree, env=env, capture_output=True, text=True)
    except FileNotFoundError:
        raise SystemExit(
            "bench_compare: --instructions needs valgrind (apt install valgrind)"
        ) from None
    found = _REFS.search(done.stderr)
    if done.returncode != 0 or found is None:
        raise SystemExit(f"bench_compare: the run failed in {tree}:\n{done.stderr[-2000:]}")
    return int(found.group(1).replace(",", "")), int(done.stdout.split()[-1])


def instructions_per_sync(tree: Path) -> dict:
    (short_i, short_n), (long_i, long_n) = (instructions(tree, c) for c in INSTRUCTION_CYCLES)
    return {"instructions_per_sync": (long_i - short_i) / (long_n - short_n)}


def compare(
    old: str, new: str, rounds: int, hub: bool, gait_cycles: int, counted: bool = False
) -> None:
    commits = {"old": resolve(old), "new": resolve(new)}
    with tempfile.TemporaryDirectory(prefix="exo-bench-compare-") as tmp:
        trees = {side: Path(tmp) / side for side in commits}
        try:
            for side, commit in commits.items():
                subprocess.run(
                    ["git", "worktree", "add", "--detach", "-q", str(trees[side]), commit],
                    cwd=REPO,
                    check=True,
                )
            runs: dict[str, list[dict]] = {"old": [], "new": []}
            for k in range(rounds):
                for side in ("old", "new"):
                    tree = trees[side]
                    figures = (
                        instructions_per_sync(tree) if counted else bench(tree, hub, gait_cycles)
                    )
                    runs[side].append(figures)
                    print(f"round {k + 1}: {side} done", file=sys.stderr, flush=True)
        finally:
            for tree in trees.values():
                subprocess.run(
                    ["git", "worktree", "remove", "--force", str(tree)],
                    cwd=REPO,
                    capture_output=True,
                )
    print_table(old, new, runs)


def print_table(old: str, new: str, runs: dict[str, list[dict]]) -> None:
    print(f"{'figure':42s} {old[:12]:>24s} {new[:12]:>24s} {'new/old':>8s}")
    for key, what, unit in FIGURES:
        olds = [r.get(key) for r in runs["old"]]
        news = [r.get(key) for r in runs["new"]]
        if None in olds or None in news:
            continue  # not measured (--no-hub) or not in that revision's bench
        ratio = statistics.median(n / o for o, n in zip(olds, news, strict=True))
        cells = [", ".join(f"{v:,.2f}" for v in values) for values in (olds, news)]
        label = f"{what} ({unit})"
        print(f"{label:42s} {cells[0]:>24s} {cells[1]:>24s} {ratio:8.3f}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("old", help="the revision to compare against (a commit, tag, branch)")
    parser.add_argument("new", help="the revision measured (e.g. HEAD)")
    parser.add_argument("--rounds", type=int, default=2, help="OLD-NEW pairs (default 2)")
    parser.add_argument("--no-hub", action="store_true", help="leave out the runs over the hub")
    parser.add_argument("--gait-cycles", type=int, default=30)
    parser.add_argument(
        "--instructions",
        action="store_true",
        help="count instructions per SYNC under valgrind instead of timing (one round will do)",
    )
    args = parser.parse_args()
    if args.rounds < 1:
        parser.error("--rounds: at least 1")
    if args.gait_cycles < 1:
        parser.error("--gait-cycles: at least 1")
    rounds = 1 if args.instructions and "--rounds" not in sys.argv else args.rounds
    compare(args.old, args.new, rounds, not args.no_hub, args.gait_cycles, args.instructions)
    return 0


if __name__ == "__main__":
    sys.exit(main())

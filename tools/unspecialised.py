"""Where CPython 3.11's specialising interpreter gives up in a lock-step run.

    python tools/unspecialised.py [--gait-cycles 2] [--top 25]

3.11 rewrites each hot bytecode instruction into a form specialised for what it meets (an
attribute in a slot, a float add, a call of a Python function), and leaves it adaptive where
it cannot: an attribute behind a ``__getattr__`` or a property, a NamedTuple's field, an enum
member read from its class, a call of ``min``, a class of more than 30 instance attributes.
Those instructions take the slow generic path every time. A profile does not show them (their
cost is spread over every line); this does: after a run, each function's instructions as
``dis.get_instructions(code, adaptive=True)`` gives them, those still ``*_ADAPTIVE`` whose
counter has backed off (executed, tried, failed), weighted by the function's calls per SYNC
(from a profiled run of the same length in a child process, so the profiler does not touch
the inspected run). The list that found issue 9's last fifth. A tool, not a test.
"""

from __future__ import annotations

import argparse
import cProfile
import dis
import pickle
import pstats
import subprocess
import sys
import tempfile
import types
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from jobs.engine import run_engine  # noqa: E402
from jobs.options import RunOptions, controller_params, make_rig  # noqa: E402

PACKAGES = ("firmware_py", "hil", "jobs")


def run(gait_cycles: int) -> int:
    """One lock-step run; returns its SYNC count."""
    options = RunOptions(gait_cycles=gait_cycles)
    rig = make_rig(options)
    with tempfile.TemporaryDirectory() as tmp:
        done = run_engine(rig, controller_params(options), rig.end_s, log_path=Path(tmp) / "b.log")
    return done.master.sync_count


def calls_per_function(gait_cycles: int, out: Path) -> None:
    """The child's part: the run under cProfile, each function's calls pickled to ``out``."""
    profile = cProfile.Profile()
    profile.enable()
    syncs = run(gait_cycles)
    profile.disable()
    calls = {key: value[1] for key, value in pstats.Stats(profile).stats.items()}  # type: ignore[attr-defined]
    out.write_bytes(pickle.dumps((syncs, calls)))


def code_objects() -> list[types.CodeType]:
    """Every function and method of the project's loaded modules."""
    found: dict[int, types.CodeType] = {}
    for name, module in list(sys.modules.items()):
        if not name.startswith(PACKAGES):
            continue
        for obj in list(vars(module).values()):
            members = vars(obj).values() if isinstance(obj, type) else (obj,)
            for member in members:
                member = getattr(member, "__func__", member)  # static and class methods
                if isinstance(member, property):
                    functions = [f for f in (member.fget, member.fset) if f is not None]
                else:
                    functions = [member]
                for function in functions:
                    if isinstance(function, types.FunctionType):
                        code = function.__code__
                        if code.co_filename.startswith(str(REPO)):
                            found[id(code)] = code
    return list(found.values())


def given_up(code: types.CodeType) -> list[str]:
    """The instructions of ``code`` that ran, tried to specialise and stayed adaptive."""
    raw = code._co_code_adaptive  # type: ignore[attr-defined]  # CPython 3.11's quickened code
    out = []
    for instruction in dis.get_instructions(code, adaptive=True):
        if instruction.opname.endswith("_ADAPTIVE"):
            counter = raw[instruction.offset + 2] | raw[instruction.offset + 3] << 8
            if counter:  # 0: never reached since quickening
                line = instruction.positions.lineno if instruction.positions else "?"
                out.append(f"line {line}: {instruction.opname} {instruction.argrepr}".rstrip())
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gait-cycles", type=int, default=2)
    parser.add_argument("--top", type=int, default=25)
    parser.add_argument("--profile-to", type=Path, help=argparse.SUPPRESS)  # the child's
    args = parser.parse_args()
    if args.gait_cycles < 1 or args.top < 1:
        parser.error("--gait-cycles and --top must be positive")
    if sys.version_info[:2] != (3, 11):
        parser.error(f"reads CPython 3.11's quickened bytecode; this is {sys.version.split()[0]}")
    if args.profile_to is not None:
        calls_per_function(args.gait_cycles, args.profile_to)
        return
    with tempfile.TemporaryDirectory() as tmp:
        counts = Path(tmp) / "calls.pickle"
        child = [sys.executable, __file__, "--gait-cycles", str(args.gait_cycles)]
        subprocess.run([*child, "--profile-to", str(counts)], check=True)
        syncs, calls = pickle.loads(counts.read_bytes())
    run(args.gait_cycles)
    rows = []
    for code in code_objects():
        per_sync = calls.get((code.co_filename, code.co_firstlineno, code.co_name), 0) / syncs
        failed = given_up(code)
        if failed and per_sync >= 0.5:
            rows.append((per_sync * len(failed), per_sync, code, failed))
    rows.sort(key=lambda row: -row[0])
    print(f"{syncs} SYNCs; functions called at least every other SYNC, by calls x instructions")
    for _, per_sync, code, failed in rows[: args.top]:
        where = Path(code.co_filename).relative_to(REPO)
        print(f"{per_sync:6.2f} calls/SYNC  {where}:{code.co_firstlineno} {code.co_name}")
        for line in failed:
            print(f"        {line}")


if __name__ == "__main__":
    main()

"""``exo bench``: how fast the rig runs, measured, in one table.

Three runs of the same walk (level walking, 30 gait cycles by default), one after the other:

1. **in one process, instrumented** (``jobs.accounting``): where a lock-step cycle's time
   goes, and the control core's and the plant's time per cycle (both legs; the core over the
   cycles where both legs assist);
2. **in one process, plain**: ``exo run --can virtual``'s engine with its bus log, simulated
   seconds per wall second, boot included, and the SYNC loop alone;
3. **over the hub**: ``exo run``'s default, two processes sharing one CPU (the HIL, which
   serves the hub, and the controller), with the same ratios and the frames the hub relayed
   per second.

Runs 2 and 3 are repeated (``--repeat``, default 3) and their medians reported with the
range: on a shared machine one run's speed moves by a fifth from minute to minute. A
benchmark, not a test: nothing here passes or fails.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import statistics
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from jobs.accounting import CycleAccounting
from jobs.engine import run_engine
from jobs.options import RunOptions, controller_params, make_rig, usable_cpus

LABELS = {
    "core": "control core",
    "plant": "plant",
    "canopen": "CANopen and codecs",
    "bus": "bus",
    "recording": "recording",
}


@dataclass
class BenchResult:
    activity: str
    speed: float
    gait_cycles: int
    simulated_s: float
    figures: dict = field(default_factory=dict)

    def as_json(self) -> dict:
        return {
            "activity": self.activity,
            "speed": self.speed,
            "gait_cycles": self.gait_cycles,
            "simulated_s": self.simulated_s,
            "cpus": len(usable_cpus()),
            "python": platform.python_version(),
            **self.figures,
        }


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q / 100.0 * (len(ordered) - 1)))]


def measure_breakdown(opts: RunOptions, work: Path) -> dict:
    rig = make_rig(opts)
    accounting = CycleAccounting()
    with accounting.install():
        run = run_engine(rig, controller_params(opts), rig.end_s, log_path=work / "acc.log")
    core, plant = accounting.core_cycles_us, accounting.plant_cycles_us
    if not core:  # no assisted cycle: every cycle, as a fallback
        core, plant = accounting.all_core_cycles_us, accounting.all_plant_cycles_us
    return {
        "core_step_us_median": statistics.median(core),
        "core_step_us_p99": _percentile(core, 99),
        "plant_step_us_median": statistics.median(plant),
        "plant_step_us_p99": _percentile(plant, 99),
        "breakdown_percent": accounting.percent(),
        "instrumented_cycle_us": run.wall_s / max(1, run.master.sync_count) * 1e6
        if run.master
        else None,
    }


def measure_in_process(opts: RunOptions, work: Path) -> dict:
    rig = make_rig(opts)
    duration, params = rig.end_s, controller_params(opts)  # the run's plan, before the clock
    started = time.perf_counter()
    run = run_engine(rig, params, duration, log_path=work / "bus.log")
    wall = time.perf_counter() - started
    assert run.master is not None, run.result.fault
    simulated = run.master.t
    return {
        "lockstep_rtf_inprocess": simulated / wall,
        "lockstep_rtf_inprocess_loop": simulated / run.master.loop_wall_s,
        "inprocess_wall_s": wall,
        "inprocess_cycle_us": run.master.loop_wall_s / run.master.sync_count * 1e6,
        "inprocess_frames": run.frames,
    }


def measure_hub(opts: RunOptions, work: Path) -> dict:
    from jobs.run import run_job  # the processes' outputs, metrics and plots
    from jobs.sweep import console_to

    (work / "hub").mkdir(exist_ok=True)
    with console_to(work / "hub" / "console.txt"):  # the controller's boot log, not the table
        metrics = run_job(dataclasses.replace(opts, out_dir=work / "hub", can=None))
    with (work / "hub" / "bus.log").open() as log:
        frames = sum(1 for _ in log)
    return {
        "lockstep_rtf_hub": metrics["real_time_ratio"],
        "lockstep_rtf_hub_loop": metrics["loop_real_time_ratio"],
        "hub_wall_s": metrics["wall_s"],
        "hub_frames_per_s": frames / metrics["wall_s"],
        "hub_fault": metrics["fault"],
    }


def _median_of(runs: list[dict]) -> dict:
    """Each figure's median over the runs, with ``<figure>_range`` (min, max) for the ratios."""
    out: dict = {}
    for key in runs[0]:
        values = [r[key] for r in runs]
        if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
            out[key] = statistics.median(values)
            if key.startswith("lockstep_rtf"):
                out[f"{key}_range"] = [min(values), max(values)]
        else:
            out[key] = values[0]
    out["repeats"] = len(runs)
    return out


def run_bench(opts: RunOptions, hub: bool = True, repeat: int = 3) -> BenchResult:
    rig = make_rig(opts)
    result = BenchResult(opts.activity, opts.speed, opts.gait_cycles, rig.end_s)
    with tempfile.TemporaryDirectory(prefix="exo-bench-") as tmp:
        work = Path(tmp)
        result.figures.update(measure_breakdown(opts, work))
        result.figures.update(_median_of([measure_in_process(opts, work) for _ in range(repeat)]))
        if hub:
            result.figures.update(_median_of([measure_hub(opts, work) for _ in range(repeat)]))
    return result


def format_table(result: BenchResult) -> str:
    f = result.figures
    lines = [
        f"exo bench: {result.activity} {result.speed:g} m/s, {result.gait_cycles} gait cycles, "
        f"{result.simulated_s:.1f} s simulated; {len(usable_cpus())} CPUs, "
        f"Python {platform.python_version()}, {os.uname().machine}",
        "",
        f"{'what':44s} figure",
        f"{'control core per 1 ms cycle, both legs':44s} median {f['core_step_us_median']:.1f} us, "
        f"p99 {f['core_step_us_p99']:.1f} us (assisted cycles)",
        f"{'plant per cycle, both legs':44s} median {f['plant_step_us_median']:.1f} us, "
        f"p99 {f['plant_step_us_p99']:.1f} us",
        f"{'lock-step, one process (--can virtual)':44s} {f['lockstep_rtf_inprocess']:.2f}x real "
        f"time ({_range(f, 'lockstep_rtf_inprocess')}), boot included; the SYNC loop "
        f"{f['lockstep_rtf_inprocess_loop']:.2f}x, {f['inprocess_cycle_us']:.0f} us a cycle",
    ]
    if "lockstep_rtf_hub" in f:
        lines += [
            f"{'lock-step over the hub (HIL serving it)':44s} {f['lockstep_rtf_hub']:.2f}x real "
            f"time ({_range(f, 'lockstep_rtf_hub')}), process start included; the SYNC loop "
            f"{f['lockstep_rtf_hub_loop']:.2f}x",
            f"{'frames through the hub':44s} {f['hub_frames_per_s']:,.0f} frames/s",
        ]
    ranked = sorted(f["breakdown_percent"].items(), key=lambda kv: -kv[1])
    shares = ", ".join(f"{LABELS[k]} {v:.0f} %" for k, v in ranked)
    lines += [
        f"{'':44s} medians of {f['repeats']} runs each",
        "",
        f"where one in-process cycle goes (instrumented, {f['instrumented_cycle_us']:.0f} us a "
        f"cycle): {shares}",
    ]
    return "\n".join(lines)


def _range(figures: dict, key: str) -> str:
    low, high = figures[f"{key}_range"]
    return f"{low:.2f}-{high:.2f}x"


def bench_json(result: BenchResult) -> str:
    return json.dumps(result.as_json(), indent=1)

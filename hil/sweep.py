"""Many runs at once: a pool of processes, each job an independent engine.

A study (seeds, devices, gains, activities) is a list of ``Job``s. ``run_jobs`` runs them in
``jobs`` worker processes (default: the CPUs this process may use) and returns their results
in the order given. A run is deterministic for its seed and shares nothing with another, so
the results are the same as running the jobs one by one (``tests/test_sweep.py`` checks it);
with one worker, or one job, everything runs in this process.

Workers are started with ``spawn``: a forked child of a process that runs threads (a test's
bus hub, a Rerun listener) can inherit a held lock.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

from firmware_py.params import ControllerParams
from hil.engine import simulate
from hil.options import RunOptions, usable_cpus
from hil.rig import SIDES


@dataclass(frozen=True)
class Job:
    """One run: its options, and controller parameters that replace the configured ones."""

    opts: RunOptions
    params: ControllerParams | None = None


def summarize(job: Job) -> dict[str, Any]:
    """The default job: run in memory, return the fault and each leg's per-stride figures."""
    sim = simulate(job.opts, job.params)
    return {
        "fault": sim.fault,
        "simulated_s": sim.run.master.t if sim.run.master else 0.0,
        **{side: sim.summary(side) for side in SIDES},
    }


def run_jobs(
    jobs: Sequence[Job],
    workers: int | None = None,
    task: Callable[[Job], Any] = summarize,
) -> list[Any]:
    """``task(job)`` for every job, ``workers`` at a time; the results in the jobs' order.
    ``task`` must be a module-level function (it is sent to the workers by name)."""
    workers = min(workers or len(usable_cpus()), len(jobs)) if jobs else 1
    if workers <= 1:
        return [task(job) for job in jobs]
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        return list(pool.map(task, jobs))

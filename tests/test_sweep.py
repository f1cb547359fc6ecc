"""Parallel runs: a process pool of independent engines gives what the jobs give one by one."""

import json

from hil.options import RunOptions
from hil.sweep import Job, run_jobs


def test_a_pool_of_engines_gives_the_results_of_the_jobs_run_one_by_one():
    jobs = [Job(RunOptions(gait_cycles=8, stand_s=1.5, seed=seed)) for seed in (1, 2, 3)]
    pooled = run_jobs(jobs, workers=2)
    alone = run_jobs(jobs, workers=1)
    assert json.dumps(pooled) == json.dumps(alone)
    assert all(r["fault"] is None for r in pooled)
    assert pooled[0]["left"]["assisted_strides"] >= 1  # the runs reached assistance
    assert json.dumps(pooled[0]) != json.dumps(pooled[1])  # and differ by seed

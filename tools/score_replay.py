"""Issue 14's score of the firmware's gait processing on every recording of ../shared/gait.

    python tools/score_replay.py [--estimator paper|refined] [--seed N] [--json FILE]

Events (foot contact against the force plate's heel strike, foot-off against its toe-off, in %
of the stride), the peak (theta_mdf against the shank angle at the true peak plantarflexion
moment, deg), the profile (Pearson r between f_des_normalized and the true moment over the true
stance, from the 12th stride on) and the missed and extra events, per recording, one row per
estimator method (both by default). How the recordings are made and scored:
``jobs/replay_score.py``. A report, not a test: nothing passes or fails here.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import dataclasses

from firmware_py.params import ESTIMATOR_METHODS, ControllerParams, EstimatorParams
from hil.gait_data import shared_gait_dir
from jobs.replay_score import format_table, recordings, score


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=0, help="the recordings' noise and jitter")
    parser.add_argument("--estimator", choices=ESTIMATOR_METHODS, help="one method (default: all)")
    parser.add_argument("--json", type=Path, help="the scores as JSON into this file")
    args = parser.parse_args()
    if not shared_gait_dir().exists():
        parser.error(f"no gait data at {shared_gait_dir()} (../shared is absent)")
    methods = [args.estimator] if args.estimator else list(ESTIMATOR_METHODS)
    params = {
        m: dataclasses.replace(ControllerParams(), estimator=EstimatorParams(m)) for m in methods
    }
    scores = [score(cycle, params[m], m, seed=args.seed) for cycle in recordings() for m in methods]
    print(format_table(scores))
    if args.json is not None:
        args.json.write_text(json.dumps([s.as_dict() for s in scores], indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""What each injected fault did, from the controller's log and the rig's truth (``metrics.json``'s
``faults``): when the controller detected it, when the rig was safe, the force after it.

* ``detected_at``: the first control period at or after the onset in which the controller had
  either leg in its FAULT mode (None: never);
* ``safe_at``: the first period at or after the onset in which the rig's truth shows both
  drives unpowered (stopped and disabled) and both cables under ``SAFE_FORCE_N``;
* ``peak_force_after_n``: the largest true cable force of either leg after the onset, and
  ``peak_force_after_safe_n`` after ``safe_at``: an unpowered gearmotor still drags (the rig's
  backdrive, 4 mm/s per N), so a fast dorsiflexion pulls a little on a free cable;
* ``reaction``: the reaction the fault expects (``hil.faults``) and ``met``: whether it came,
  for ``go safe`` within ``DETECTION_BUDGET_S`` of the onset (or the fault's own detection time,
  where CiA 301 sets one: a heartbeat consumer's); for ``keep assisting``, no trip and
  assistance after the onset.
"""

from __future__ import annotations

import numpy as np

from firmware_py.canbus import plan
from hil.faults import FaultSpec
from hil.rig import SIDES

SAFE_FORCE_N = 5.0
DETECTION_BUDGET_S = 0.020  # issue 12: every communication and actuator fault within 20 ms
#: faults whose detection CiA 301 times: the master's heartbeat consumer (three periods)
DETECTION_BY_PROTOCOL_S = {"drive-heartbeat": 3 * plan.HEARTBEAT_MS / 1000.0}


def fault_records(
    faults: list[tuple[FaultSpec, float]],
    ctrl: dict[str, np.ndarray],
    truth: dict[str, np.ndarray],
) -> list[dict]:
    return [_record(spec, onset, ctrl, truth) for spec, onset in faults]


def _record(spec: FaultSpec, onset: float, ctrl: dict, truth: dict) -> dict:
    t = ctrl["t"]
    faulted = np.zeros(len(t), dtype=bool)
    for side in SIDES:
        faulted |= ctrl[f"{side}_fault"].astype(bool)
    after = (t >= onset - 1e-9) & faulted
    detected_at = float(t[after][0]) if after.any() else None
    tt = truth["t"]
    safe = np.ones(len(tt), dtype=bool)
    for side in SIDES:
        safe &= (truth[f"{side}_powered"] < 0.5) & (truth[f"{side}_force"] < SAFE_FORCE_N)
    candidates = np.flatnonzero(safe & (tt >= onset - 1e-9))
    safe_at = float(tt[candidates[0]]) if len(candidates) else None
    peak = _peak(truth, tt >= onset)
    after_safe = None if safe_at is None else _peak(truth, tt >= safe_at)
    budget = DETECTION_BY_PROTOCOL_S.get(spec.name, 0.0) + DETECTION_BUDGET_S
    if spec.kind.reaction == "keep assisting":  # no trip, and assistance after the onset
        assisted = np.zeros(len(t), dtype=bool)
        for side in SIDES:
            assisted |= ctrl[f"{side}_assisting"].astype(bool)
        met = detected_at is None and bool((assisted & (t >= onset)).any())
    else:
        met = detected_at is not None and safe_at is not None and detected_at - onset <= budget
    return {
        "name": spec.text,
        "description": spec.kind.description,
        "onset": onset,
        "detected_at": detected_at,
        "detection_ms": None if detected_at is None else round(1000 * (detected_at - onset), 3),
        "reaction": spec.kind.reaction,
        "safe_at": safe_at,
        "peak_force_after_n": peak,
        "peak_force_after_safe_n": after_safe,
        "met": met,
    }


def _peak(truth: dict, window: np.ndarray) -> float:
    return max(float(np.max(truth[f"{side}_force"][window], initial=0.0)) for side in SIDES)

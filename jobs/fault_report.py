"""What each injected fault did, from the controller's log and the rig's truth (``metrics.json``'s
``faults``): when it was detected, when the rig was safe, the force after it.

* ``effect_at``: when the fault first showed (the first frame a lossy bus lost, the moment a
  stumbling foot was caught); the onset for the others. Detection is timed from it;
* ``detected_at``: the first control period at or after the effect in which the controller had
  either leg in its FAULT mode; for ``controller-kill``, which leaves no controller to detect
  anything, when the drives' own consumers had both motors unpowered (None: never);
* ``drives_off_at``: the first period after the effect in which the rig's truth shows both
  drives unpowered (stopped and disabled);
* ``safe_at``: the first period after the effect in which, besides, both cables are under
  ``SAFE_FORCE_N``: an unpowered gearmotor still drags (the rig's backdrive, 4 mm/s per N), so
  a cable pulled at the fault's moment takes a while to go slack;
* ``peak_force_after_n``: the largest true cable force of either leg after the onset, and
  ``peak_force_after_safe_n`` after ``safe_at``;
* ``reaction``: the reaction the fault expects (``hil.faults``) and ``met``: whether it came.
  ``go safe``: detected within ``DETECTION_BUDGET_S`` of the effect and safe in the record;
  ``keep assisting``: no trip, and assistance after the onset; ``hold slack``: no force above
  ``SLACK_LIMIT_N`` in the fault's slack window (``slack_window``: where the person's new
  behaviour has set in, see ``SLACK_WINDOWS``), trip or not.
"""

from __future__ import annotations

import math

import numpy as np

from hil.faults import STUMBLE_S, FaultSpec
from hil.plant.human import INITIATION_S
from hil.rig import SIDES

SAFE_FORCE_N = 5.0
SLACK_LIMIT_N = 10.0  # issue 12: outside assistance and pretension, no force above 10 N
DETECTION_BUDGET_S = 0.020  # issue 12: every communication and actuator fault within 20 ms
#: where a ``hold slack`` fault's cable must be slack, from its effect (s; None: to the end)
SLACK_WINDOWS: dict[str, tuple[float, float | None]] = {
    "stumble": (0.0, STUMBLE_S),  # while the foot is caught
    "stand-still": (INITIATION_S, None),  # once standing
    "walk-backward": (INITIATION_S, None),  # after the first second of it
}


def fault_records(
    faults: list[tuple[FaultSpec, float, float]],
    ctrl: dict[str, np.ndarray] | None,
    truth: dict[str, np.ndarray],
) -> list[dict]:
    """``faults``: each fault with its onset and its effect (NaN: at the onset); ``ctrl``:
    the controller's log (None when a killed controller left none)."""
    return [_record(spec, onset, effect, ctrl, truth) for spec, onset, effect in faults]


def injected_faults(nodes) -> list[tuple[FaultSpec, float, float]]:
    """A node set's faults as ``fault_records`` takes them."""
    return [
        (spec, onset, effect)
        for (spec, onset), effect in zip(nodes.injected, nodes.fault_effects(), strict=True)
    ]


def simulate_fault(fault: str, gait_cycles: int = 9):
    """One in-process lock-step run (``jobs.engine``, nominal device, seed 0, LW) with
    ``fault`` injected: the engine's run and the fault's record."""
    import dataclasses

    from jobs.engine import run_engine
    from jobs.options import RunOptions, controller_params, make_rig

    opts = dataclasses.replace(RunOptions(gait_cycles=gait_cycles), faults=(fault,))
    rig = make_rig(opts)
    run = run_engine(rig, controller_params(opts), rig.end_s)
    assert run.master is not None, run.result.fault
    ctrl = run.master.trace.arrays()
    (record,) = fault_records(injected_faults(run.nodes), ctrl, run.nodes.truth.arrays(rig))
    return run, record


def _first(t: np.ndarray, mask: np.ndarray) -> float | None:
    hits = np.flatnonzero(mask)
    return float(t[hits[0]]) if len(hits) else None


def _record(spec: FaultSpec, onset: float, effect: float, ctrl: dict | None, truth: dict) -> dict:
    effect = onset if math.isnan(effect) else effect
    tt = truth["t"]
    later = tt >= effect - 1e-9
    off = np.ones(len(tt), dtype=bool)
    slack = np.ones(len(tt), dtype=bool)
    for side in SIDES:
        off &= truth[f"{side}_powered"] < 0.5
        slack &= truth[f"{side}_force"] < SAFE_FORCE_N
    drives_off_at = _first(tt, off & later)
    safe_at = _first(tt, off & slack & later)
    if spec.name == "controller-kill" or ctrl is None:
        detected_at = drives_off_at  # the drives' own detection
    else:
        faulted = np.zeros(len(ctrl["t"]), dtype=bool)
        for side in SIDES:
            faulted |= ctrl[f"{side}_fault"].astype(bool)
        detected_at = _first(ctrl["t"], faulted & (ctrl["t"] >= effect - 1e-9))
    record = {
        "name": spec.text,
        "description": spec.kind.description,
        "onset": onset,
        "effect_at": effect,
        "detected_at": detected_at,
        "detection_ms": None if detected_at is None else round(1000 * (detected_at - effect), 3),
        "reaction": spec.kind.reaction,
        "drives_off_at": drives_off_at,
        "safe_at": safe_at,
        "safe_ms": None if safe_at is None else round(1000 * (safe_at - effect), 3),
        "peak_force_after_n": _peak(truth, tt >= onset),
        "peak_force_after_safe_n": None if safe_at is None else _peak(truth, tt >= safe_at),
    }
    reaction = spec.kind.reaction
    if reaction == "keep assisting":
        record["met"] = detected_at is None and _assisted_after(ctrl, onset)
    elif reaction == "hold slack":
        start, length = SLACK_WINDOWS[spec.name]
        end = None if length is None else effect + start + length
        window = (tt >= effect + start) & (tt <= (end if end is not None else math.inf))
        sides = (spec.target,) if spec.target in SIDES else SIDES
        peak = max(float(np.max(truth[f"{s}_force"][window], initial=0.0)) for s in sides)
        record["slack_window"] = [effect + start, end]
        record["slack_peak_n"] = peak
        record["met"] = peak <= SLACK_LIMIT_N
    else:
        record["met"] = (
            detected_at is not None
            and safe_at is not None
            and detected_at - effect <= DETECTION_BUDGET_S + 1e-9
        )
    return record


def _assisted_after(ctrl: dict | None, onset: float) -> bool:
    if ctrl is None:
        return False
    assisted = np.zeros(len(ctrl["t"]), dtype=bool)
    for side in SIDES:
        assisted |= ctrl[f"{side}_assisting"].astype(bool)
    return bool((assisted & (ctrl["t"] >= onset)).any())


def _peak(truth: dict, window: np.ndarray) -> float:
    return max(float(np.max(truth[f"{side}_force"][window], initial=0.0)) for side in SIDES)

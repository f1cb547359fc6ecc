"""``exo bench`` reports what the issue asks of it. Its figures are measurements of a shared
machine: only their presence and consistency are checked, never their size."""

import json

from firmware_py.cli import main

KEYS = (
    "core_step_us_median",
    "core_step_us_p99",
    "plant_step_us_median",
    "lockstep_rtf_inprocess",
    "lockstep_rtf_hub",
    "hub_frames_per_s",
    "breakdown_percent",
)


def test_bench_json_has_every_figure(capsys):
    assert main(["bench", "--gait-cycles", "8", "--repeat", "1", "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    for key in KEYS:
        assert key in figures, key
    shares = figures["breakdown_percent"]
    assert set(shares) == {"core", "plant", "canopen", "bus", "recording"}
    assert abs(sum(shares.values()) - 100.0) < 1e-6
    assert all(v > 0 for v in shares.values())
    assert figures["core_step_us_median"] <= figures["core_step_us_p99"]
    assert figures["hub_fault"] is None

"""``exo replay``: the firmware's gait processing on a researcher's IMU file."""

import json
import subprocess
import sys

import numpy as np
import pytest

from firmware_py.cli import main
from hil.gait_data import sample_walk


def _write_csv(path, walk, rates=True, rate_hz_note=""):
    cols = ["t", "shank_angle", "foot_angle"] + (["shank_rate", "foot_rate"] if rates else [])
    rows = [",".join(cols)]
    for i, t in enumerate(walk.time):
        vals = [t, walk.shank_angle[i], walk.foot_pitch[i]]
        if rates:
            vals += [walk.shank_rate[i], walk.foot_rate[i]]
        rows.append(",".join(f"{v:.6f}" for v in vals))
    path.write_text("\n".join(rows) + "\n")


@pytest.fixture(scope="module")
def walk_240hz(gait_cycles):
    cycle = next(c for c in gait_cycles if c.activity == "LW" and c.speed == 1.3)
    return sample_walk(cycle, 14, rate_hz=240.0, angle_noise_deg=0.2, stride_jitter=0.02), cycle


@pytest.mark.parametrize("with_rates", [True, False])
def test_replay_writes_strides(tmp_path, walk_240hz, with_rates, capsys):
    walk, _cycle = walk_240hz
    csv_path, out = tmp_path / "imu.csv", tmp_path / "result.json"
    _write_csv(csv_path, walk, rates=with_rates)
    assert main(["replay", str(csv_path), "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    strides = doc["strides"]
    assert len(strides) == 13  # the first heel strike opens the file, the others are found
    for s in strides:
        assert set(s) >= {
            "t_foot_contact",
            "t_foot_off",
            "theta_fc",
            "theta_fo",
            "theta_mdf",
            "mu",
            "sigma1",
            "sigma2",
        }
        assert s["t_foot_contact"] < s["t_foot_off"]
    assert strides[0]["mu"] == 15.0 and strides[0]["sigma1"] == 10.0  # Table S1 initial values
    contacts = np.array([s["t_foot_contact"] for s in strides])
    truth = walk.heel_strikes[1 : len(contacts) + 1]
    assert np.all(np.abs(contacts - truth) < 0.04)
    assert abs(strides[-1]["mu"] - 23.5) < 3.0
    assert "samples" not in doc
    assert "13 strides" in capsys.readouterr().out


def test_replay_with_the_refined_estimator(tmp_path, walk_240hz):
    """``--estimator refined``: the same strides, each contact nearer the force plate's heel
    strike than the paper's maximum foot pitch, and the method named in the result."""
    walk, _ = walk_240hz
    csv_path = tmp_path / "imu.csv"
    _write_csv(csv_path, walk)
    docs = {}
    for method in ("paper", "refined"):
        out = tmp_path / f"{method}.json"
        assert main(["replay", str(csv_path), "--out", str(out), "--estimator", method]) == 0
        docs[method] = json.loads(out.read_text())
    assert docs["refined"]["estimator"] == "refined" and docs["paper"]["estimator"] == "paper"
    errors = {}
    for method, doc in docs.items():
        contacts = np.array([s["t_foot_contact"] for s in doc["strides"]])
        errors[method] = np.abs(contacts - walk.heel_strikes[1 : len(contacts) + 1])
    assert len(errors["refined"]) == len(errors["paper"]) == 13
    assert np.median(errors["refined"]) < np.median(errors["paper"])


def test_replay_samples_and_newtons(tmp_path, walk_240hz):
    walk, _ = walk_240hz
    csv_path, out = tmp_path / "imu.csv", tmp_path / "result.json"
    _write_csv(csv_path, walk)
    assert main(["replay", str(csv_path), "--out", str(out), "--samples", "--body-mass", "80"]) == 0
    doc = json.loads(out.read_text())
    samples = doc["samples"]
    assert len(samples) == pytest.approx(walk.time[-1] * 100, abs=2)  # processed at 100 Hz
    assert {s["phase"] for s in samples} == {"stance", "swing"}
    peak = max(s["f_des_normalized"] for s in samples)
    assert 0.95 < peak <= 1.0
    assert all(s["f_des_normalized"] == 0.0 for s in samples if s["phase"] == "swing")
    assert doc["amplitude_n"] == pytest.approx(0.15 * 80 * 9.81)
    s = max(samples, key=lambda s: s["f_des_n"])
    assert s["f_des_n"] == pytest.approx(s["f_des_normalized"] * doc["amplitude_n"])


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("t,shank_angle\n0,1\n0.01,2\n", "missing column(s) foot_angle"),
        (
            "t,shank_angle,foot_angle\n0,1,2\n0.01,x,2\n",
            "line 3: column 'shank_angle': 'x' is not a number",
        ),
        (
            "t,shank_angle,foot_angle\n0,1,2\n0.01,1,2\n0.01,1,2\n",
            "line 4: time 0.01 does not increase",
        ),
        ("t,shank_angle,foot_angle\n0,1,2\n0.01,1\n", "line 3: no value in column 'foot_angle'"),
        ("t,shank_angle,foot_angle\n0,1,nan\n", "line 2: column 'foot_angle' is nan"),
        ("", "the file is empty"),
        ("t,shank_angle,foot_angle\n0,1,2\n", "needs at least two samples"),
    ],
)
def test_malformed_file_gets_one_line_and_status_2(tmp_path, content, message):
    bad = tmp_path / "bad.csv"
    bad.write_text(content)
    out = tmp_path / "result.json"
    proc = subprocess.run(
        [sys.executable, "-m", "firmware_py.cli", "replay", str(bad), "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("exo replay: error: ")
    assert message in lines[0]
    assert not out.exists()


def test_bad_flags_exit_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["replay", "x.csv", "--out", "r.json", "--body-mass", "-3"])
    assert exc.value.code == 2
    assert main(["replay", str(tmp_path / "none.csv"), "--out", str(tmp_path / "r.json")]) == 2
    assert "no such file" in capsys.readouterr().err

"""TOML configuration: defaults of Table S1, subjects of Table S2, clear errors."""

import pytest

from firmware_py.config import ConfigError, load_config, params_from_dict
from firmware_py.params import SUBJECTS, ControllerParams


def test_defaults_are_table_s1():
    p = ControllerParams()
    assert p.profile.assist_fraction == 0.15
    assert (p.profile.sigma1_initial, p.profile.sigma2_initial, p.profile.mu_initial) == (
        10.0,
        5.0,
        15.0,
    )
    assert p.stance.k_all == 12.5 and p.stance.admittance_b == 15.7 and p.stance.admittance_m == 0
    assert (p.swing.kp, p.swing.ki, p.swing.kd) == (23.0, 0.0001, 1.8)
    assert p.profile.update_gain == 0.3 and p.supervisor.silent_strides == 5
    assert p.control_rate_hz == 1000.0 and p.imu_rate_hz == 100.0


def test_subjects_of_table_s2():
    assert SUBJECTS["P3"].mass_kg == 80.0 and SUBJECTS["P3"].lever_arm_mm == 110.0
    assert SUBJECTS["P7"].lever_arm_mm == 85.0
    assert ControllerParams().amplitude_n == pytest.approx(0.15 * 74.0 * 9.81)


def test_file_overrides_only_what_it_names(tmp_path):
    f = tmp_path / "exo.toml"
    f.write_text('subject = "P3"\n[profile]\nassist_fraction = 0.2\n[stance]\nadmittance_m = 0.5\n')
    p = load_config(f)
    assert p.subject.name == "P3" and p.profile.assist_fraction == 0.2
    assert p.stance.admittance_m == 0.5 and p.stance.k_all == 12.5


def test_custom_subject_table():
    p = params_from_dict({"subject": {"name": "S9", "mass_kg": 61.0, "lever_arm_mm": 92}})
    assert (p.subject.name, p.subject.mass_kg, p.subject.lever_arm_mm) == ("S9", 61.0, 92.0)


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        (
            {"profile": {"update_gain": 1.5}},
            r"'profile.update_gain' = 1.5 is outside .*\[0.0, 1.0\]",
        ),
        ({"profile": {"gain": 0.3}}, r"unknown key 'profile.gain' \(allowed: .*update_gain"),
        ({"swingg": {}}, r"unknown key 'swingg'"),
        ({"subject": "P9"}, r"subject 'P9' is not one of P1"),
        ({"subject": {"name": "X", "mass_kg": 70}}, r"subject table needs lever_arm_mm"),
        ({"stance": {"k_all": "stiff"}}, r"'stance.k_all' must be a number"),
        ({"stance": {"k_all": True}}, r"'stance.k_all' must be a number"),
        ({"supervisor": {"silent_strides": 2.5}}, r"must be a whole number"),
        ({"stance": 3}, r"'stance' must be a table"),
        ({"profile": {"min_sigma": 5.0, "max_sigma": 4.0}}, r"min_sigma' must be below"),
        ({"imu_rate_hz": 2000.0, "control_rate_hz": 1000.0}, r"must not exceed"),
        ({"estimator": {"method": "magic"}}, r"'estimator.method' = 'magic' is not one of"),
        ({"estimator": {"kind": "paper"}}, r"unknown key 'estimator.kind'"),
        ({"estimator": "refined"}, r"'estimator' must be a table"),
        ({"estimator": {"sigma2_divisor": 0.2}}, r"'estimator.sigma2_divisor' = 0.2 is outside"),
    ],
)
def test_bad_values_name_the_key_and_the_range(doc, message):
    with pytest.raises(ConfigError, match=message):
        params_from_dict(doc)


def test_bad_files(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_config(tmp_path / "missing.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[profile\nassist_fraction = 0.2\n")
    with pytest.raises(ConfigError, match=r"broken.toml: not valid TOML"):
        load_config(broken)
    wrong = tmp_path / "wrong.toml"
    wrong.write_text("[profile]\nassist_fraction = 0.9\n")
    with pytest.raises(ConfigError, match=r"wrong.toml: 'profile.assist_fraction' = 0.9"):
        load_config(wrong)


def test_every_parameter_can_be_set_within_its_range():
    """A parameter without a range would be refused as an unknown key: a lab could not set it,
    and its default would hold silently."""
    import dataclasses

    from firmware_py.config import _SECTIONS, RANGES

    for section, cls in _SECTIONS.items():
        for f in dataclasses.fields(cls):
            assert f.name in RANGES[section], f"{section}.{f.name} has no range"
            low, high = RANGES[section][f.name]
            default = getattr(cls(), f.name)
            assert low <= default <= high, f"{section}.{f.name} = {default} outside its range"
            params_from_dict({section: {f.name: default}})


def test_the_estimator_is_the_papers_unless_the_file_says():
    assert params_from_dict({}).estimator.method == "paper"
    assert params_from_dict({"estimator": {"method": "refined"}}).estimator.method == "refined"
    tuned = params_from_dict({"estimator": {"method": "refined", "peak_stance_fraction": 0.7}})
    assert tuned.estimator.refined and tuned.estimator.peak_stance_fraction == 0.7

"""Controller configuration from a TOML file, validated key by key.

Every parameter of ``firmware_py.params`` can be set; anything left out keeps the paper's value
(Table S1). A file looks like::

    subject = "P3"      # Table S2 by name, or a [subject] table (mass_kg, lever_arm_mm)

    [profile]
    assist_fraction = 0.20

    [stance]
    admittance_b = 15.7

Errors name the file, the key and the allowed range, and nothing is half-applied: ``load_config``
either returns a complete ``ControllerParams`` or raises ``ConfigError``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

from firmware_py.params import (
    ESTIMATOR_METHODS,
    SUBJECTS,
    ControllerParams,
    DeviceModel,
    EstimatorParams,
    GaitEventParams,
    ProfileParams,
    StanceParams,
    Subject,
    SupervisorParams,
    SwingParams,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

INF = math.inf

#: Allowed range of every numeric key, inclusive.
RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "profile": {
        "assist_fraction": (0.0, 0.4),
        "sigma1_initial": (0.5, 40.0),
        "sigma2_initial": (0.5, 40.0),
        "mu_initial": (-30.0, 80.0),
        "update_gain": (0.0, 1.0),
        "max_delta_sigma": (0.0, 50.0),
        "max_delta_mu": (0.0, 90.0),
        "min_sigma": (0.01, 50.0),
        "max_sigma": (0.1, 90.0),
        "mdf_smoothing_samples": (1, 51),
        "mdf_tie_tolerance_deg": (0.0, 10.0),
    },
    "events": {
        "fc_hysteresis_deg": (0.1, 30.0),
        "fc_min_rise_deg": (0.0, 120.0),
        "min_swing_s": (0.0, 2.0),
        "fo_hysteresis_dps": (1.0, 1000.0),
        "fo_hysteresis_fraction": (0.0, 1.0),
        "fo_max_rate_dps": (-2000.0, 0.0),
        "fo_min_shank_travel_deg": (0.0, 90.0),
        "fo_max_pitch_deg": (-60.0, 60.0),
        "min_stance_s": (0.0, 2.0),
    },
    "estimator": {
        "fc_onset_fraction": (0.05, 1.0),
        "fc_refine_window_s": (0.02, 0.5),
        "fo_recovery_fraction": (0.1, 1.0),
        "peak_stance_fraction": (0.3, 0.95),
        "sigma1_divisor": (1.0, 8.0),
        "sigma2_divisor": (1.0, 8.0),
        "fall_time_divisor": (0.5, 8.0),
    },
    "stance": {
        "k_all": (0.1, 1000.0),
        "admittance_b": (0.01, 1000.0),
        "admittance_m": (0.0, 1000.0),
        "takeup_gain": (0.0, 500.0),
    },
    "swing": {
        "target_max_force": (0.0, 50.0),
        "kp": (0.0, 1000.0),
        "ki": (0.0, 1000.0),
        "kd": (0.0, 100.0),
        "max_step_mm": (0.0, 50.0),
    },
    "supervisor": {
        "silent_strides": (0, 1000),
        "pretension_force_n": (1.0, 200.0),
        "pretension_speed_mm_s": (0.1, 200.0),
        "pretension_max_travel_mm": (1.0, 500.0),
        "release_slack_mm": (0.0, 100.0),
        "position_speed_mm_s": (0.1, 1000.0),
        "position_gain": (0.1, 1000.0),
        "position_tolerance_mm": (0.01, 20.0),
        "move_timeout_s": (0.1, 120.0),
        "force_limit_n": (1.0, 2000.0),
        "min_force_n": (-500.0, -1.0),
        "min_position_mm": (-1000.0, 0.0),
        "max_position_mm": (0.0, 1000.0),
        "limit_horizon_s": (0.0, 1.0),
        "max_speed_mm_s": (1.0, 5000.0),
        "static_rate_dps": (0.0, 500.0),
        "static_time_s": (0.01, 60.0),
        "imu_timeout_s": (0.01, 10.0),
        "fault_release_max_s": (0.0, 1.0),
        "slack_retraction_mm_s": (0.0, 5000.0),
        "assistance_end_force_n": (0.0, 200.0),
        "shutdown_wait_max_s": (0.0, 10.0),
        "shank_reversal_deg": (0.1, 90.0),
        "stalled_shank_rate_dps": (0.0, 100.0),
        "stalled_shank_time_s": (0.01, 10.0),
        "foot_flat_rate_dps": (0.0, 500.0),
        "foot_flat_time_s": (0.01, 10.0),
    },
    "subject": {
        "mass_kg": (20.0, 200.0),
        "height_m": (0.5, 2.5),
        "lever_arm_mm": (20.0, 300.0),
    },
    "device": {
        "k_all_n_per_mm": (0.1, 1000.0),
        "k_peak_n_per_mm": (0.1, 1000.0),
        "slack_mm": (0.0, 100.0),
        "loop_delay_ms": (0.0, 100.0),
        "drive_bandwidth_hz": (0.5, 1000.0),
        "drive_damping": (0.05, 5.0),
        "phase_margin_deg": (10.0, 85.0),
    },
    "": {
        "control_rate_hz": (10.0, 10000.0),
        "imu_rate_hz": (1.0, 2000.0),
        "imu_latency_s": (0.0, 0.2),
        "imu_angle_correction": (0.05, 1.0),
    },
}

_SECTIONS: dict[str, type] = {
    "profile": ProfileParams,
    "events": GaitEventParams,
    "stance": StanceParams,
    "swing": SwingParams,
    "supervisor": SupervisorParams,
}


#: tables of the same file that describe the installation, not the control
INSTALLATION_KEYS = ("bus", "nodes")


class ConfigError(ValueError):
    """A configuration file or value that cannot be used, with the key that is wrong."""


def _configs_folder() -> Path:
    from importlib import resources

    return Path(str(resources.files("firmware_py") / "configs"))


def packaged_config(name: str) -> Path:
    """A configuration shipped with the firmware (``firmware_py/configs/NAME.toml``)."""
    return _configs_folder() / f"{name}.toml"


#: The controller as tuned for the emulated rig: what ``exo run`` uses unless told otherwise.
EMULATED_RIG_CONFIG = "emulated_rig"


def packaged_config_names() -> list[str]:
    return sorted(p.stem for p in _configs_folder().glob("*.toml"))


def resolve_config(value: str | Path) -> Path:
    """A configuration file's path, or the name of a packaged one (``table_s1``)."""
    path = Path(value)
    if path.exists() or path.suffix:
        return path
    if str(value) in packaged_config_names():
        return packaged_config(str(value))
    names = ", ".join(packaged_config_names())
    raise ConfigError(f"{value}: no such file, nor a packaged configuration ({names})")


def read_toml(path: str | Path, error: type[ValueError] = ConfigError) -> dict[str, Any]:
    """A TOML file's tables; a missing or malformed file is ``error`` naming it."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None


def load_config(path: str | Path) -> ControllerParams:
    """Read and validate a TOML configuration file."""
    return _params_from_file(path, read_toml(path))


def _params_from_file(path: str | Path, data: dict[str, Any]) -> ControllerParams:
    try:
        return params_from_dict(data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def params_from_dict(
    data: dict[str, Any], base: ControllerParams | None = None
) -> ControllerParams:
    """Build parameters from a parsed TOML document (or any nested dict)."""
    base = base or ControllerParams()
    changes: dict[str, Any] = {}
    for key, value in data.items():
        if key in _SECTIONS:
            changes[key] = _section(key, value, getattr(base, key))
        elif key == "subject":
            changes["subject"] = _subject(value)
        elif key == "device":
            changes["device"] = _device(value)
        elif key == "estimator":
            changes["estimator"] = _estimator(value)
        elif key in RANGES[""]:
            changes[key] = _number("", key, value)
        elif key in INSTALLATION_KEYS:
            continue  # the bus and its nodes: firmware_py.installation reads them
        else:
            allowed = ", ".join(
                sorted(
                    [*_SECTIONS, "device", "estimator", "subject", *INSTALLATION_KEYS, *RANGES[""]]
                )
            )
            raise ConfigError(f"unknown key '{key}' (allowed: {allowed})")
    if "device" in changes:
        changes["stance"] = stance_from_device(
            changes["device"], changes.get("stance", base.stance), data.get("stance", {})
        )
    params = dataclasses.replace(base, **changes)
    _check_consistency(params)
    return params


#: the stance keys an identified ``[device]`` table determines
DERIVED_FROM_DEVICE = ("k_all", "admittance_b")


def _estimator(table: Any) -> EstimatorParams:
    """``[estimator] method = "paper" | "refined"``, and the refined one's numbers."""
    if not isinstance(table, dict):
        raise ConfigError(f"'estimator' must be a table, got {type(table).__name__}")
    method = table.get("method", "paper")
    if method not in ESTIMATOR_METHODS:
        raise ConfigError(
            f"'estimator.method' = {method!r} is not one of {', '.join(ESTIMATOR_METHODS)}"
        )
    numbers = {}
    for key, value in table.items():
        if key == "method":
            continue
        if key not in RANGES["estimator"]:
            allowed = ", ".join(["method", *sorted(RANGES["estimator"])])
            raise ConfigError(f"unknown key 'estimator.{key}' (allowed: {allowed})")
        numbers[key] = _number("estimator", key, value)
    return EstimatorParams(method, **numbers)


def _device(table: Any) -> DeviceModel:
    if not isinstance(table, dict):
        raise ConfigError(f"'device' must be a table, got {type(table).__name__}")
    values = {}
    for key, value in table.items():
        if key not in RANGES["device"]:
            allowed = ", ".join(sorted(RANGES["device"]))
            raise ConfigError(f"unknown key 'device.{key}' (allowed: {allowed})")
        values[key] = _number("device", key, value)
    required = {f.name for f in dataclasses.fields(DeviceModel)} - {"phase_margin_deg"}
    missing = sorted(required - values.keys())
    if missing:
        raise ConfigError(f"'device' needs {', '.join(missing)}")
    return DeviceModel(**values)


def stance_from_device(device: DeviceModel, stance: StanceParams, given: Any) -> StanceParams:
    """K_all from the identified curve; B from the phase-margin rule on the device
    (``firmware_py.core.identification.admittance_for_device``)."""
    from firmware_py.core.identification import admittance_for_device

    clash = [k for k in DERIVED_FROM_DEVICE if isinstance(given, dict) and k in given]
    if clash:
        raise ConfigError(
            f"'stance.{clash[0]}' is derived from the [device] table: set one or the other"
        )
    b = admittance_for_device(device)
    return dataclasses.replace(stance, k_all=device.k_all_n_per_mm, admittance_b=b)


def _check_consistency(p: ControllerParams) -> None:
    """Relations between keys that single ranges cannot express."""
    if p.profile.min_sigma >= p.profile.max_sigma:
        raise ConfigError("'profile.min_sigma' must be below 'profile.max_sigma'")
    if p.imu_rate_hz > p.control_rate_hz:
        raise ConfigError("'imu_rate_hz' must not exceed 'control_rate_hz'")
    sup = p.supervisor
    if sup.release_slack_mm > sup.max_position_mm - sup.min_position_mm:
        raise ConfigError("'supervisor.release_slack_mm' exceeds the motor position range")


def _section(name: str, table: Any, base: Any) -> Any:
    if not isinstance(table, dict):
        raise ConfigError(f"'{name}' must be a table, got {type(table).__name__}")
    changes = {}
    for key, value in table.items():
        if key not in RANGES[name]:
            allowed = ", ".join(sorted(RANGES[name]))
            raise ConfigError(f"unknown key '{name}.{key}' (allowed: {allowed})")
        changes[key] = _number(name, key, value)
    return dataclasses.replace(base, **changes)


def _subject(value: Any) -> Subject:
    if isinstance(value, str):
        if value not in SUBJECTS:
            raise ConfigError(f"subject '{value}' is not one of {', '.join(SUBJECTS)}")
        return SUBJECTS[value]
    if not isinstance(value, dict):
        raise ConfigError("'subject' must be a name (P1..P8) or a table")
    name = value.get("name", "custom")
    if not isinstance(name, str):
        raise ConfigError("'subject.name' must be a string")
    base = SUBJECTS.get(name, SUBJECTS["P1"])
    fields = {k: v for k, v in value.items() if k != "name"}
    required = {"mass_kg", "lever_arm_mm"} - fields.keys() if name not in SUBJECTS else set()
    if required:
        raise ConfigError(f"subject table needs {', '.join(sorted(required))}")
    numbers = {}
    for key, v in fields.items():
        if key not in RANGES["subject"]:
            raise ConfigError(
                f"unknown key 'subject.{key}' (allowed: name, "
                f"{', '.join(sorted(RANGES['subject']))})"
            )
        numbers[key] = _number("subject", key, v)
    return dataclasses.replace(base, name=name, **numbers)


def _number(section: str, key: str, value: Any) -> float | int:
    full = f"{section}.{key}" if section else key
    lo, hi = RANGES[section][key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"'{full}' must be a number, got {value!r}")
    if not math.isfinite(value) or not lo <= value <= hi:
        raise ConfigError(f"'{full}' = {value} is outside the allowed range [{lo}, {hi}]")
    if isinstance(lo, int) and isinstance(hi, int):
        if not float(value).is_integer():
            raise ConfigError(f"'{full}' must be a whole number, got {value}")
        return int(value)
    return float(value)


def read_config_data(path: str | Path) -> dict[str, Any]:
    """A configuration file's parsed tables, checked as ``load_config`` checks them."""
    data = read_toml(path)
    _params_from_file(path, data)
    return data


def dump_config(data: dict[str, Any]) -> str:
    """TOML text for a configuration's data: top-level values, then one table per section
    (the shapes ``params_from_dict`` reads: numbers and strings, tables one level deep)."""

    def value(v: Any) -> str:
        if isinstance(v, bool) or not isinstance(v, (int, float, str)):
            raise ConfigError(f"cannot write {v!r} into a configuration")
        return json.dumps(v) if isinstance(v, str) else repr(v)

    plain = [f"{k} = {value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    tables = [
        "\n".join([f"[{name}]", *(f"{k} = {value(v)}" for k, v in table.items())])
        for name, table in data.items()
        if isinstance(table, dict)
    ]
    return "\n\n".join(["\n".join(plain), *tables]).strip() + "\n"

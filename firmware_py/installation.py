"""The installation: the bus's bitrate, each node's ID and device file, from the TOML.

A lab whose nodes have other IDs, or whose IMU is of another make, edits its configuration
file, nothing else::

    [bus]
    bitrate = 1000000          # bit/s; the plan's worst-case load must fit the budget

    [nodes.drive_left]
    node_id = 12
    dcf = "drives/left.dcf"    # relative to this file; a bare name is one of firmware_py/dcf

    [nodes.imu_left]
    node_id = 22

Every node of the bus plan can be named (``controller``, ``drive_left``, ``drive_right``,
``imu_left``, ``imu_right``, ``loadcell``); what is left out keeps the plan's default. The node
IDs are applied to the bus plan (``plan.use_node_ids``) before anything opens the bus, so the
master, the emulated nodes, the DBC, the bus-load check and the Rerun decoder all follow. Each
node's DCF is checked against the plan when the master boots
(``firmware_py.master.configuration``): a DCF written for another node ID, or whose PDOs are
not the plan's, is refused with the file and the object named.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from firmware_py.canbus import plan
from firmware_py.config import ConfigError

#: CiA 301's bit rates (bit/s)
BITRATES = (10_000, 20_000, 50_000, 125_000, 250_000, 500_000, 800_000, 1_000_000)
NODE_KEYS = ("node_id", "dcf")


@dataclass(frozen=True)
class Installation:
    bitrate: int = 1_000_000
    node_ids: dict[str, int] = field(default_factory=dict)  # only the ones set in the file
    dcf_files: dict[str, Path] = field(default_factory=dict)

    def apply(self) -> None:
        """The node IDs onto the bus plan (its defaults for the nodes not named)."""
        plan.use_node_ids(self.node_ids)

    def check_bus_load(self) -> None:
        from firmware_py.canbus import busload

        rep = busload.report(self.bitrate)
        if rep["load_percent_worst"] > rep["limit_percent"]:
            raise ConfigError(
                f"'bus.bitrate' = {self.bitrate}: the plan's worst-case load is "
                f"{rep['load_percent_worst']:.1f} %, over the {rep['limit_percent']:.0f} % budget"
            )


def load_installation(path: str | Path | None) -> Installation:
    """The installation of a configuration file (the plan's defaults without one)."""
    if path is None:
        return Installation()
    from firmware_py.config import read_toml

    try:
        return installation_from_dict(read_toml(path), Path(path).resolve().parent)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def installation_from_dict(data: dict[str, Any], base_dir: Path) -> Installation:
    """The ``[bus]`` and ``[nodes.*]`` tables of a parsed configuration (others ignored)."""
    bitrate = _bitrate(data.get("bus", {}))
    nodes = data.get("nodes", {})
    if not isinstance(nodes, dict):
        raise ConfigError(f"'nodes' must be tables [nodes.NAME], got {type(nodes).__name__}")
    ids: dict[str, int] = {}
    files: dict[str, Path] = {}
    for name, table in nodes.items():
        if name not in plan.NODE_BY_NAME:
            known = ", ".join(n.name for n in plan.NODES)
            raise ConfigError(f"unknown node 'nodes.{name}' (the plan's nodes: {known})")
        if not isinstance(table, dict):
            raise ConfigError(f"'nodes.{name}' must be a table")
        for key in table.keys() - set(NODE_KEYS):
            raise ConfigError(f"unknown key 'nodes.{name}.{key}' (allowed: {', '.join(NODE_KEYS)})")
        if "node_id" in table:
            ids[name] = _node_id(name, table["node_id"])
        if "dcf" in table:
            if name == plan.CONTROLLER.name:
                raise ConfigError("'nodes.controller.dcf': the controller is the master, no DCF")
            files[name] = _dcf(name, table["dcf"], base_dir)
    _check_unique(ids)
    installation = Installation(bitrate, ids, files)
    installation.check_bus_load()
    return installation


def _bitrate(table: Any) -> int:
    if not isinstance(table, dict):
        raise ConfigError("'bus' must be a table")
    for key in table.keys() - {"bitrate"}:
        raise ConfigError(f"unknown key 'bus.{key}' (allowed: bitrate)")
    value = table.get("bitrate", 1_000_000)
    if isinstance(value, bool) or value not in BITRATES:
        rates = ", ".join(str(r) for r in BITRATES)
        raise ConfigError(f"'bus.bitrate' = {value!r} is not a CiA 301 bit rate ({rates})")
    return int(value)


def _node_id(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 127:
        raise ConfigError(f"'nodes.{name}.node_id' = {value!r}: a CANopen node ID is 1-127")
    return value


def _dcf(name: str, value: Any, base_dir: Path) -> Path:
    if not isinstance(value, str) or not value:
        raise ConfigError(f"'nodes.{name}.dcf' must be a file name")
    from firmware_py.master.configuration import DCF_DIR

    given = Path(value)
    path = given if given.is_absolute() else base_dir / given
    if not path.exists() and given.name == value:
        path = DCF_DIR / value  # a bare name: one of the project's own
    if not path.is_file():
        raise ConfigError(f"'nodes.{name}.dcf' = {value!r}: no such file ({path})")
    return path


def _check_unique(ids: dict[str, int]) -> None:
    final = {n.name: ids.get(n.name, n.node_id) for n in plan.DEFAULT_NODES}
    seen: dict[int, str] = {}
    for name, node_id in final.items():
        if node_id in seen:
            raise ConfigError(
                f"'nodes.{name}.node_id' = {node_id} is also {seen[node_id]}'s: IDs are unique"
            )
        seen[node_id] = name

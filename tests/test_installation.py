"""An installation of its own: node IDs, bitrate and device files from the configuration.

A lab whose nodes have other IDs edits its TOML only: the bus plan, the master, the emulated
nodes, the DBC and the bus-load check follow it."""

from __future__ import annotations

import dataclasses

import cantools
import pytest

from firmware_py.canbus import plan
from firmware_py.cli import main
from firmware_py.config import ConfigError, load_config
from firmware_py.installation import installation_from_dict, load_installation
from firmware_py.master.configuration import DCF_DIR, ConfigurationError, load_dcf
from jobs.engine import run_engine
from jobs.options import RunOptions, controller_params, make_rig

LAB = """
[bus]
bitrate = 1000000

[nodes.drive_left]
node_id = 12

[nodes.drive_right]
node_id = 13

[nodes.imu_left]
node_id = 22

[nodes.loadcell]
node_id = 31
dcf = "loadcell.dcf"
"""


@pytest.fixture
def default_plan_after():
    yield
    plan.use_node_ids({})


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ({"nodes": {"drive_middle": {"node_id": 3}}}, r"unknown node 'nodes.drive_middle'"),
        ({"nodes": {"imu_left": {"node_id": 0}}}, r"'nodes.imu_left.node_id' = 0: .* 1-127"),
        ({"nodes": {"imu_left": {"node_id": 128}}}, r"node ID is 1-127"),
        ({"nodes": {"imu_left": {"node_id": 11}}}, r"= 11 is also drive_right's"),
        ({"nodes": {"imu_left": {"id": 21}}}, r"unknown key 'nodes.imu_left.id'"),
        ({"nodes": {"loadcell": {"dcf": "nowhere.dcf"}}}, r"'nodes.loadcell.dcf' .* no such"),
        ({"nodes": {"controller": {"dcf": "imu.dcf"}}}, r"the controller is the master"),
        ({"bus": {"bitrate": 300_000}}, r"not a CiA 301 bit rate"),
        ({"bus": {"bitrate": 500_000}}, r"worst-case load is 126.6 %, over the 65 % budget"),
        ({"bus": {"speed": 1}}, r"unknown key 'bus.speed'"),
    ],
)
def test_a_wrong_installation_is_named(tmp_path, doc, message):
    with pytest.raises(ConfigError, match=message):
        installation_from_dict(doc, tmp_path)


def test_the_controller_parameters_of_the_same_file_are_unchanged(tmp_path):
    config = tmp_path / "lab.toml"
    config.write_text('subject = "P3"\n' + LAB)
    assert load_config(config).subject.name == "P3"
    installation = load_installation(config)
    assert installation.node_ids == {
        "drive_left": 12,
        "drive_right": 13,
        "imu_left": 22,
        "loadcell": 31,
    }
    assert installation.dcf_files == {"loadcell": DCF_DIR / "loadcell.dcf"}


def test_a_dcf_pinned_to_another_node_is_refused(tmp_path):
    pinned = (DCF_DIR / "imu.dcf").read_text().replace("NodeName=imu", "NodeID=0x30\nNodeName=imu")
    (tmp_path / "imu.dcf").write_text(pinned)
    with pytest.raises(ConfigurationError, match=r"imu.dcf is for node 48, .* has node 20"):
        load_dcf(plan.imu("left"), tmp_path / "imu.dcf")


def test_a_run_on_other_node_ids_boots_and_assists(tmp_path, default_plan_after):
    """The whole stack on the lab's IDs: the emulated nodes answer on them, the master boots
    them from the same DCFs ($NODEID) and controls; the bus carries the new COB-IDs only."""
    config = tmp_path / "lab.toml"
    config.write_text(LAB)
    load_installation(config).apply()
    opts = dataclasses.replace(RunOptions(), gait_cycles=8)
    rig = make_rig(opts)
    run = run_engine(rig, controller_params(opts), rig.end_s, log_path=tmp_path / "bus.log")
    assert run.master is not None and run.result.fault is None, run.result.fault
    arrays = run.master.trace.arrays()
    assert arrays["left_assisting"].any() and arrays["right_assisting"].any()
    assert max(arrays["left_force"]) > 50.0  # the cables pulled
    with (tmp_path / "bus.log").open() as log:
        cob_ids = {int(line.split()[2].split("#")[0], 16) for line in log}
    assert {0x18C, 0x18D, 0x196, 0x19F, 0x195, 0x30C, 0x30D} <= cob_ids
    assert not cob_ids & {0x18A, 0x18B, 0x194, 0x19E, 0x30A, 0x30B}  # the default nodes' PDOs


def test_the_dbc_and_the_bus_load_follow(tmp_path, default_plan_after, capsys):
    config = tmp_path / "lab.toml"
    config.write_text(LAB)
    assert main(["dbc", "--config", str(config), "--path", str(tmp_path / "lab.dbc")]) == 0
    frames = {
        m.name: m.frame_id for m in cantools.database.load_file(tmp_path / "lab.dbc").messages
    }
    assert frames["DRIVE_FB_LEFT"] == 0x18C and frames["LOADCELL"] == 0x19F
    assert main(["bus-load", "--config", str(config), "--json"]) == 0
    assert '"cob_id": "0x18C"' in capsys.readouterr().out

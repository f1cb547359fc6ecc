"""The bus plan, its worst-case load, the transports and the DBC."""

import json

import cantools
import pytest

from firmware_py.canbus import busload, dbc, plan
from firmware_py.canbus.codec import CODECS
from firmware_py.canbus.transport import TransportError, bus_config, parse_can_spec
from firmware_py.cli import main


def test_worst_case_frame_bits():
    # Davis et al. 2007 for 11-bit identifiers
    assert [busload.worst_case_bits(n) for n in (0, 1, 2, 4, 6, 8)] == [55, 65, 75, 95, 115, 135]
    with pytest.raises(ValueError):
        busload.worst_case_bits(9)


def test_plan_fits_its_budget_at_one_megabit():
    rep = busload.report(1_000_000)
    assert rep["load_percent_worst"] <= busload.LOAD_LIMIT_PERCENT == 65.0
    assert sum(f["load_percent"] for f in rep["frames"]) == pytest.approx(rep["load_percent_worst"])
    names = {f["name"] for f in rep["frames"]}
    assert {"SYNC", "DRIVE_CMD", "DRIVE_FB_LEFT", "LOADCELL", "IMU_RIGHT"} <= names
    # halving the bit rate doubles the load
    assert busload.report(500_000)["load_percent_worst"] == pytest.approx(
        2 * rep["load_percent_worst"]
    )


def test_bus_load_command(capsys):
    assert main(["bus-load", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["load_percent_worst"] <= 65.0 and rep["bitrate"] == 1_000_000
    assert main(["bus-load", "--bitrate", "500000"]) == 1  # over the limit at 500 kbit/s
    assert "total (worst case)" in capsys.readouterr().out


def test_every_pdo_fits_a_frame_and_ids_are_unique():
    cobs = [p.cob_id for p in plan.PDOS]
    assert len(cobs) == len(set(cobs))
    reserved = (
        {plan.SYNC_COB_ID, plan.NMT_COB_ID}
        | {0x700 + n.node_id for n in plan.NODES}
        | {0x80 + n.node_id for n in plan.NODES}
        | {0x580 + n.node_id for n in plan.NODES}
        | {0x600 + n.node_id for n in plan.NODES}
    )
    assert not set(cobs) & reserved
    for p in plan.PDOS:
        assert 0 < p.length <= 8, p.name


def test_shared_command_rpdo_maps_each_drive_onto_its_half():
    cmd = plan.PDO_BY_NAME["DRIVE_CMD"]
    left, right = cmd.mapping_for("drive_left"), cmd.mapping_for("drive_right")
    assert left == [(0x60FF, 0, 32)] + [(0x0005, 0, 8)] * 4
    assert right == [(0x0005, 0, 8)] * 4 + [(0x60FF, 0, 32)]


def test_codec_round_trip_and_saturation():
    codec = CODECS["IMU_LEFT"]
    data = codec.pack(12.346, -150.0, 20.0, 300.0)
    assert codec.unpack(data) == pytest.approx((12.35, -150.0, 20.0, 300.0))
    assert CODECS["LOADCELL"].unpack(CODECS["LOADCELL"].pack(5000.0, -1.0)) == pytest.approx(
        (3276.7, -1.0)
    )


def test_drive_scaling():
    s = plan.DriveScaling(pulley_radius_mm=20.0)
    assert s.mm_per_count == pytest.approx(2 * 3.141592653589793 * 20 / (66 * 4096))
    assert s.mm(s.counts(12.5)) == pytest.approx(12.5, abs=s.mm_per_count)


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        ("virtual", {"interface": "exo_memory", "channel": "exo"}),
        ("virtual:bench", {"interface": "exo_memory", "channel": "bench"}),
        ("socketcan:vcan0", {"interface": "socketcan", "channel": "vcan0"}),
        (
            "socketcand:127.0.0.1:29536",
            {
                "interface": "exo_socketcand",
                "host": "127.0.0.1",
                "port": 29536,
                "channel": "can0",
                "tcp_tune": True,
            },
        ),
    ],
)
def test_can_specs(spec, expected):
    assert parse_can_spec(spec) == expected


@pytest.mark.parametrize(
    "spec", ["pcan", "socketcan", "socketcand:host", "socketcand:h:x", "socketcand:h:70000"]
)
def test_bad_can_specs(spec):
    with pytest.raises(TransportError):
        parse_can_spec(spec)


def test_python_can_environment_when_no_flag(monkeypatch):
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "from-env")
    config = bus_config(None)
    assert config["interface"] == "virtual" and config["channel"] == "from-env"


def test_committed_dbc_is_current_and_loads(capsys):
    assert main(["dbc", "--check"]) == 0
    db = cantools.database.load_file(str(dbc.default_path()))
    assert db.get_message_by_frame_id(0x181).name == "DRIVE_CMD"
    fb = db.get_message_by_name("LOADCELL")
    assert fb.get_signal_by_name("force_left").scale == 0.1
    assert fb.get_signal_by_name("force_left").unit == "N"
    assert db.decode_message(0x70A, b"\x05") == {"nmt_state_drive_left": "OPERATIONAL"}
    emcy = db.decode_message(0x08A, bytes([0x10, 0x23, 0x03, 0, 0, 0, 0, 0]))
    assert emcy["emcy_code_drive_left"] == 0x2310 and emcy["emcy_register_drive_left"] == 3


def test_dbc_check_fails_when_stale(tmp_path, capsys):
    stale = tmp_path / "exo.dbc"
    stale.write_text('VERSION "old"\n')
    assert main(["dbc", "--check", "--path", str(stale)]) == 2
    assert "stale" in capsys.readouterr().err
    assert main(["dbc", "--path", str(stale)]) == 0
    assert main(["dbc", "--check", "--path", str(stale)]) == 0

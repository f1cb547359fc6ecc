"""The deployed controller records its own session: every frame it sends and receives, in
candump ``-L`` lines that python-can reads back, rotated by size, nothing lost at a rotation."""

from __future__ import annotations

import can

from firmware_py.canbus import plan
from firmware_py.master.app import run_controller
from firmware_py.params import ControllerParams
from tests.bus_support import hil_on_memory_bus, new_channel


def test_the_controller_records_every_frame_it_sends_and_receives(tmp_path):
    channel = new_channel()
    log = tmp_path / "controller_bus.log"
    with hil_on_memory_bus(channel):
        result = run_controller(
            f"virtual:{channel}",
            ControllerParams(),
            1.0,
            tmp_path,
            bus_log=log,
            bus_log_max_bytes=100_000,
            log=lambda line: None,
        )
    assert result.unwritten == [] and result.fault is None
    # the rotated files carry their time and count in the name; the base file is the newest
    files = [*sorted(tmp_path.glob("controller_bus_*.log")), log]
    assert len(files) >= 3  # ~7,400 frames a second, rotated every 100 kB
    frames = [m for f in files for m in can.LogReader(f)]
    syncs = [m for m in frames if m.arbitration_id == plan.SYNC_COB_ID]
    assert len(syncs) == round(result.simulated_s * plan.CONTROL_RATE_HZ)
    assert all(not m.is_rx for m in syncs)  # sent by the controller: T
    feedback = plan.PDO_BY_NAME["DRIVE_FB_LEFT"].cob_id
    received = [m for m in frames if m.arbitration_id == feedback]
    assert received and all(m.is_rx for m in received)
    # the boot is in it too: the NMT reset and the SDO exchange with every node
    assert frames[0].arbitration_id in (plan.NMT_COB_ID, 0x701)
    for n in plan.SLAVES:
        assert any(m.arbitration_id == 0x580 + n.node_id for m in frames), n.name

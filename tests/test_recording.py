"""Lock-step bus logs: exactly what python-can's candump writer writes for the same frames
stamped with SYNC time, and readable back frame for frame."""

import can
import pytest

from firmware_py.canbus import plan
from firmware_py.canbus.recording import LOG_CHANNEL, SimTimeLogWriter, bus_logger


def _frames() -> list[can.Message]:
    frames = []
    for k in range(2500):  # across the writer's blocks
        frames.append(can.Message(arbitration_id=plan.SYNC_COB_ID, is_extended_id=False))
        frames.append(
            can.Message(arbitration_id=0x18A, data=k.to_bytes(6, "little"), is_extended_id=False)
        )
        if k % 500 == 0:
            frames += [
                can.Message(arbitration_id=0x701, data=b"\x05", is_extended_id=False),
                can.Message(arbitration_id=0x12345, data=b"\x01\x02", is_extended_id=True),
                can.Message(arbitration_id=0x123, is_remote_frame=True, is_extended_id=False),
                can.Message(is_error_frame=True, data=b"\x00"),
                can.Message(arbitration_id=0x000, data=b"", is_extended_id=False),
            ]
    return frames


def _python_can_reference(path, frames) -> None:
    """python-can's writer, each frame stamped with the SYNC count's time, as received."""
    writer = can.CanutilsLogWriter(str(path), channel=LOG_CHANNEL)
    syncs = 0
    for m in frames:
        if m.arbitration_id == plan.SYNC_COB_ID and not m.is_extended_id:
            syncs += 1
        writer.on_message_received(
            can.Message(
                timestamp=round(syncs / plan.CONTROL_RATE_HZ, 6),
                arbitration_id=m.arbitration_id,
                is_extended_id=m.is_extended_id,
                is_remote_frame=m.is_remote_frame,
                is_error_frame=m.is_error_frame,
                dlc=m.dlc,
                data=m.data,
                channel=LOG_CHANNEL,
            )
        )
    writer.stop()


def test_the_fast_writer_writes_what_python_can_writes(tmp_path):
    frames = _frames()
    ours = SimTimeLogWriter(str(tmp_path / "ours.log"))
    for m in frames:
        m.is_rx = False  # the direction a vcan recorder sees: a lock-step log says R anyway
        ours.on_message_received(m)
    ours.stop()
    _python_can_reference(tmp_path / "reference.log", frames)
    assert (tmp_path / "ours.log").read_bytes() == (tmp_path / "reference.log").read_bytes()
    back = list(can.LogReader(str(tmp_path / "ours.log")))
    assert len(back) == len(frames)
    assert back[-1].timestamp == pytest.approx(2.5)


def test_a_lock_step_log_is_candump(tmp_path):
    with pytest.raises(ValueError, match="candump"):
        bus_logger(str(tmp_path / "bus.blf"), lockstep=True)

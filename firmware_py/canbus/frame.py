"""An 11-bit CAN data frame, built for the 1 kHz path.

``can.Message``'s constructor takes thirteen keyword arguments and checks the data's type;
one costs 1.2 us here, and a lock-step cycle builds five or six (the SYNC's answers, the
command, telemetry), on both sides of the bus. ``DataFrame`` is a ``can.Message`` (python-can,
canopen and the loggers take it as one) whose constructor sets the same fields directly from
the two that vary: half the cost. Any other frame is a plain ``can.Message``.
"""

from __future__ import annotations

from typing import Any

import can


class DataFrame(can.Message):
    """A data frame with an 11-bit identifier, received-direction, no timestamp yet."""

    __slots__ = ()

    def __init__(
        self, arbitration_id: int = 0, data: bytes | bytearray = b"", **general: Any
    ) -> None:
        if general:  # copy, deepcopy and anyone else who builds one by keywords
            super().__init__(arbitration_id=arbitration_id, data=data, **general)
            return
        self.timestamp = 0.0
        self.arbitration_id = arbitration_id
        self.is_extended_id = False
        self.is_remote_frame = False
        self.is_error_frame = False
        self.channel = None
        self.is_fd = False
        self.is_rx = True
        self.bitrate_switch = False
        self.error_state_indicator = False
        # a bytearray, as can.Message's: some of python-can's interfaces change a sent frame's
        # data in place (gs_usb pads it to 8 bytes), which bytes would not allow
        self.data = data if type(data) is bytearray else bytearray(data)
        self.dlc = len(self.data)


def restamped(msg: can.Message, timestamp: float, is_rx: bool, channel: str) -> can.Message:
    """A copy of ``msg``'s frame with another time, direction and channel (for a log)."""
    return can.Message(
        timestamp=timestamp,
        arbitration_id=msg.arbitration_id,
        is_extended_id=msg.is_extended_id,
        is_remote_frame=msg.is_remote_frame,
        is_error_frame=msg.is_error_frame,
        is_fd=msg.is_fd,
        is_rx=is_rx,
        dlc=msg.dlc,
        data=msg.data,
        channel=channel,
    )

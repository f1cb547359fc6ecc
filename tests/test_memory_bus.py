"""The in-memory bus: one order for everyone, frames handed over as sent, a crashed listener
isolated, and python-can's interface contract."""

import can
import pytest

from firmware_py.canbus.memory_bus import MemoryBus, MemoryWire, release_wire
from tests.bus_support import FrameCollector, new_channel


def _frame(cob: int, data: bytes = b"") -> can.Message:
    return can.Message(arbitration_id=cob, data=data, is_extended_id=False)


class Responder(can.Listener):
    """Answers a SYNC with two frames, sent from inside the delivery of the SYNC."""

    def __init__(self, bus: MemoryBus) -> None:
        self.bus = bus

    def on_message_received(self, msg: can.Message) -> None:
        if msg.arbitration_id == 0x080:
            self.bus.send(_frame(0x18A, b"\x01"))
            self.bus.send(_frame(0x19E, b"\x02"))


@pytest.fixture
def channel():
    name = new_channel()
    yield name
    release_wire(name)


def test_answers_come_after_the_frame_that_asked_in_one_order_for_everyone(channel):
    recorder, node, master = MemoryBus(channel), MemoryBus(channel), MemoryBus(channel)
    seen = FrameCollector()
    recorder.add_listener(seen)
    node.add_listener(Responder(node))
    master.send(_frame(0x080))
    master.send(_frame(0x181, b"\x03"))
    # breadth first: the SYNC reaches everyone before the answers it caused are delivered
    assert [m.arbitration_id for m in seen.frames] == [0x080, 0x18A, 0x19E, 0x181]
    assert [master.recv(0).arbitration_id for _ in range(2)] == [0x18A, 0x19E]
    assert master.recv(0) is None
    for bus in (recorder, node, master):
        bus.shutdown()


def test_a_frame_is_handed_over_as_sent_not_copied(channel):
    sender, receiver = MemoryBus(channel), MemoryBus(channel)
    frame = _frame(0x123, b"\xaa")
    sender.send(frame)
    received = receiver.recv(0)
    assert received is frame
    assert received.channel == channel and received.timestamp > 0
    sender.shutdown()
    receiver.shutdown()


def test_filters_apply_to_queued_and_pushed_frames(channel):
    sender = MemoryBus(channel)
    pulled = MemoryBus(channel, can_filters=[{"can_id": 0x18A, "can_mask": 0x7FF}])
    pushed = MemoryBus(channel)
    pushed.set_filters([{"can_id": 0x19E, "can_mask": 0x7FF}])
    seen = FrameCollector()
    pushed.add_listener(seen)
    for cob in (0x18A, 0x19E, 0x080):
        sender.send(_frame(cob))
    assert [pulled.recv(0).arbitration_id, pulled.recv(0)] == [0x18A, None]
    assert [m.arbitration_id for m in seen.frames] == [0x19E]
    for bus in (sender, pulled, pushed):
        bus.shutdown()


class Crashing(can.Listener):
    def __init__(self) -> None:
        self.errors: list[BaseException] = []

    def on_message_received(self, msg: can.Message) -> None:
        raise ValueError("a node's bug")

    def on_error(self, exc: Exception) -> None:
        self.errors.append(exc)


def test_a_listener_that_raises_falls_silent_and_the_rest_of_the_bus_goes_on(channel):
    sender, broken, other = MemoryBus(channel), MemoryBus(channel), MemoryBus(channel)
    crashing, seen = Crashing(), FrameCollector()
    broken.add_listener(crashing)
    other.add_listener(seen)
    sender.send(_frame(0x080))  # the sender is not told: a node's crash is not a send error
    sender.send(_frame(0x081))
    assert [type(e) for e in crashing.errors] == [ValueError]
    assert broken.failures and broken.failures[0][0] is crashing
    assert broken.listeners == []  # detached: it got the first frame only
    assert [m.arbitration_id for m in seen.frames] == [0x080, 0x081]
    for bus in (sender, broken, other):
        bus.shutdown()


def test_waiting_on_an_empty_bus(channel):
    bus = MemoryBus(channel)
    with pytest.raises(can.CanOperationError, match="wait forever"):
        bus.recv()  # nothing else runs in this thread: it would never return
    assert bus.recv(0.01) is None  # a timeout is waited out (real-time pacing)
    bus.shutdown()
    with pytest.raises(can.CanOperationError, match="shut down"):
        bus.send(_frame(0x080))


def test_a_python_can_interface(channel):
    bus = can.Bus(interface="exo_memory", channel=channel)
    other = MemoryBus(channel)
    assert isinstance(bus, MemoryBus) and bus.wire is other.wire
    bus.send(_frame(0x701, b"\x05"))
    assert other.recv(0).data == b"\x05"
    assert other.wire.frames == 1
    bus.shutdown()
    other.shutdown()


def test_a_bus_on_its_own_wire_is_alone():
    wire = MemoryWire("private")
    a, b = MemoryBus(wire_=wire), MemoryBus(wire_=wire)
    a.send(_frame(0x100))
    assert b.recv(0).arbitration_id == 0x100
    a.shutdown()
    b.shutdown()
    assert wire.buses == []

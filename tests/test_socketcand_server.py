"""The serving bus: the program that opens ``serve:HOST:PORT`` is the hub and a node on the
bus at once (the HIL in ``exo run``). Its own frames and the clients' share one order, it
never waits on a client that does not read, and its log keeps every frame."""

from __future__ import annotations

import logging
import socket
import threading
import time

import can
import pytest

from firmware_py.canbus.transport import TransportError, close_bus, open_bus, parse_can_spec

logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)


def _join(server: can.BusABC) -> can.BusABC:
    """A python-can client; it waits for the greeting in its constructor, so the server is
    served meanwhile (the HIL serves it from its loop)."""
    opened: list[can.BusABC] = []
    thread = threading.Thread(target=lambda: opened.append(open_bus(server.client_spec)))
    thread.start()
    while thread.is_alive():
        server.recv(0.01)
    thread.join()
    return opened[0]


def _closing(client: can.BusABC) -> threading.Thread:
    """Close a client in order (FIN, then read to the server's FIN) while the test serves."""
    thread = threading.Thread(target=close_bus, args=(client,))
    thread.start()
    return thread


def _frame(cob: int, i: int) -> can.Message:
    return can.Message(arbitration_id=cob, data=i.to_bytes(2, "little"), is_extended_id=False)


def _pump(server: can.BusABC, client: can.BusABC, expected: int, timeout: float = 10.0):
    """Serve until ``client`` has read ``expected`` frames; the server's own receipts too."""
    got, served, deadline = [], [], time.monotonic() + timeout
    while len(got) < expected and time.monotonic() < deadline:
        msg = server.recv(0.0)
        if msg is not None:
            served.append((msg.arbitration_id, bytes(msg.data)))
        msg = client.recv(0.01)
        if msg is not None:
            got.append((msg.arbitration_id, bytes(msg.data)))
    return got, served


def test_the_serving_program_and_its_clients_share_one_bus(tmp_path):
    server = open_bus("serve:127.0.0.1:0", log_path=tmp_path / "bus.log")
    a, b = _join(server), _join(server)
    for i in range(50):
        server.send(_frame(0x181, i))  # the server's own frames: to every client
        a.send(_frame(0x201, i))  # a client's: to the server and the other client
    a.flush()
    got_b, served = _pump(server, b, 100)
    assert sorted(c for c, _ in got_b) == [0x181] * 50 + [0x201] * 50
    for cob in (0x181, 0x201):  # each sender's frames in its own order
        assert [int.from_bytes(d, "little") for c, d in got_b if c == cob] == list(range(50))
    while (msg := server.recv(0.05)) is not None:
        served.append((msg.arbitration_id, bytes(msg.data)))
    assert [c for c, _ in served] == [0x201] * 50  # it does not receive its own frames
    closing = [_closing(bus) for bus in (a, b)]
    server.shutdown()
    for thread in closing:
        thread.join()
    logged = [line.split()[2] for line in (tmp_path / "bus.log").read_text().splitlines()]
    assert len(logged) == 100
    assert [x for x in logged if x.startswith("201#")] == [
        f"201#{i.to_bytes(2, 'little').hex().upper()}" for i in range(50)
    ]


def test_a_client_that_does_not_read_never_stalls_the_server():
    """100,000 frames (2.5 MB of text) to a client that reads nothing: the sends return."""
    server = open_bus("serve:127.0.0.1:0")
    idle = socket.create_connection(("127.0.0.1", int(server.client_spec.rpartition(":")[2])))
    idle.sendall(b"< open can0 >< rawmode >")
    deadline = time.monotonic() + 0.3
    while time.monotonic() < deadline:  # accept it, greet it, take its commands
        server.recv(0.05)
    started = time.monotonic()
    for i in range(100_000):
        server.send(_frame(0x181, i & 0xFFFF))
        if i % 100 == 99:
            server.recv(0.0)
    assert time.monotonic() - started < 30.0  # generous: it is the not-blocking that counts
    idle.close()
    server.shutdown()


def test_frames_sent_just_before_a_client_closes_are_kept(tmp_path):
    server = open_bus("serve:127.0.0.1:0", log_path=tmp_path / "bus.log")
    client = _join(server)
    for i in range(300):
        client.send(_frame(0x000 + 0x77, i))
    closing = _closing(client)  # FIN right after the last frame, as the controller ends a run
    seen = 0
    deadline = time.monotonic() + 5.0
    while seen < 300 and time.monotonic() < deadline:
        seen += server.recv(0.05) is not None
    server.shutdown()
    closing.join()
    assert seen == 300
    assert len((tmp_path / "bus.log").read_text().splitlines()) == 300


def test_serve_spec_is_checked():
    assert parse_can_spec("serve:127.0.0.1:0")["listen_port"] == 0
    for bad in ("serve:", "serve:127.0.0.1", "serve:127.0.0.1:x", "serve:127.0.0.1:70000"):
        with pytest.raises(TransportError):
            parse_can_spec(bad)

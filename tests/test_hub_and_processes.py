"""The local bus hub (``exo bus-hub``, and the same hub served by a program that takes part in
the bus: the HIL in ``exo run``), the controller and the HIL as separate processes, and the
bus log."""

import io
import json
import queue
import threading
import time

import can
import cantools
import numpy as np
import pytest

from firmware_py.canbus import dbc
from firmware_py.canbus.transport import close_bus, open_bus
from firmware_py.cli import main
from jobs.bus_hub import run_hub
from jobs.run import RunOptions, run_job


def _serving_program(ready: queue.Queue, stop: threading.Event) -> None:
    """A program that serves the bus and reads it, as the HIL does."""
    bus = open_bus("serve:127.0.0.1:0")
    ready.put(bus.client_spec.rpartition(":")[2])
    while not stop.is_set():
        bus.recv(0.05)
    bus.shutdown()


@pytest.fixture(params=["bus-hub", "serving-bus"])
def hub_port(request):
    ready: queue.Queue = queue.Queue()
    stop = threading.Event()
    if request.param == "bus-hub":
        target, kwargs = run_hub, {"port": 0, "ready": ready.put}
    else:
        target, kwargs = _serving_program, {"ready": ready, "stop": stop}
    thread = threading.Thread(target=target, kwargs=kwargs, daemon=True)
    thread.start()
    yield int(ready.get(timeout=10))
    stop.set()


def _client(port):
    return can.Bus(
        interface="socketcand", host="127.0.0.1", port=port, channel="can0", tcp_tune=True
    )


def _drain(bus, expected, timeout=10.0):
    frames, deadline = [], time.monotonic() + timeout
    while len(frames) < expected and time.monotonic() < deadline:
        msg = bus.recv(0.5)
        if msg is not None:
            frames.append((msg.arbitration_id, bytes(msg.data)))
    return frames


def test_one_order_for_everyone_and_nothing_lost_on_disconnect(hub_port):
    import logging

    logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)
    listeners = [_client(hub_port), _client(hub_port)]
    senders = [_client(hub_port), _client(hub_port)]
    n = 400

    def send(bus, cob):
        for i in range(n):
            bus.send(
                can.Message(arbitration_id=cob, data=i.to_bytes(2, "little"), is_extended_id=False)
            )
        close_bus(bus)  # disconnect right after the last frame

    threads = [threading.Thread(target=send, args=(b, 0x100 + k)) for k, b in enumerate(senders)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    seen = [_drain(b, 2 * n) for b in listeners]
    for b in listeners:
        b.shutdown()
    assert len(seen[0]) == 2 * n
    assert seen[0] == seen[1]  # the same sequence for every client
    for cob in (0x100, 0x101):  # every frame of each sender, in its own order
        assert [int.from_bytes(d, "little") for c, d in seen[0] if c == cob] == list(range(n))


def test_hub_answers_bad_commands_without_dropping_the_client(hub_port):
    import socket

    with socket.create_connection(("127.0.0.1", hub_port)) as s:
        assert s.recv(16) == b"< hi >"
        s.sendall(b"< open can0 >< rawmode >")
        time.sleep(0.1)
        s.sendall(b"< send 12X 1 00 >< bogus >< send 123 2 aa bb >")
        time.sleep(0.2)
        reply = s.recv(256)
    assert b"< error malformed send >" in reply and b"< error unknown command >" in reply


@pytest.fixture(scope="module")
def hub_run(tmp_path_factory):
    """The main job on its default transport: the HIL process serving the hub, the controller
    process joining it."""
    out = tmp_path_factory.mktemp("run")
    metrics = run_job(RunOptions(gait_cycles=11, out_dir=out))
    return out, metrics


def test_controller_and_hil_as_processes_on_the_hub(hub_run):
    out, metrics = hub_run
    assert metrics["fault"] is None
    assert "separate processes" in metrics["transport"]
    assert len(metrics["strides"]) == 11
    for name in ("bus.log", "metrics.json", "tracking.png", "controller.npz", "hil.npz"):
        assert (out / name).exists(), name
    assert json.loads((out / "metrics.json").read_text())["activity"] == "LW"


def test_assistance_over_canopen_after_identification(hub_run):
    """The real bus path (boot, SYNC, PDOs, two processes), the controller configured by
    identification first: it assists, within the whole-loop tests' margin from physics (no
    force at all would leave about 40 % of the peak)."""
    _, metrics = hub_run
    assert metrics["identification"]["fault"] is None
    assert metrics["device"]["name"] == "nominal"
    for side in ("left", "right"):
        summary = metrics[f"{side}_summary"]
        assert summary["assisted_strides"] >= 4, summary
        assert summary["mean"]["rmse_percent"] < 20.0, summary


def test_recorded_bus_log_decodes_to_what_the_nodes_sent(hub_run):
    out, _ = hub_run
    db = cantools.database.load_file(str(dbc.default_path()))
    forces = []
    positions = 0
    for msg in can.LogReader(str(out / "bus.log")):
        if msg.arbitration_id == 0x19E:
            forces.append(db.decode_message(msg.arbitration_id, msg.data)["force_left"])
        elif msg.arbitration_id == 0x18A:
            decoded = db.decode_message(msg.arbitration_id, msg.data)
            assert set(decoded) == {"position_actual_left", "statusword_left"}
            positions += 1
    sent = np.load(out / "hil.npz")["left_load_cell"]  # what the amplifier node digitised
    assert len(forces) == len(sent) == positions
    assert np.max(np.abs(np.asarray(forces) - sent)) <= 0.051  # 0.1 N resolution


@pytest.mark.parametrize(
    ("stdin", "error"),
    [("", "--can -: no bus on stdin"), ("nonsense:7\n", "nonsense")],
)
def test_a_controller_waiting_for_its_bus_on_stdin_refuses_none_or_a_bad_one(
    monkeypatch, capsys, stdin, error
):
    """``exo run`` starts the controller before the HIL has its port and hands it the bus on
    stdin (``--can -``): an empty or malformed line is a usage error, not a crash."""
    monkeypatch.setattr("sys.stdin", io.StringIO(stdin))
    assert main(["controller", "--can", "-", "--duration", "1"]) == 2
    assert error in capsys.readouterr().err

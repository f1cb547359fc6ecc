"""The HIL rig as a program: the emulated person and every emulated node on one bus.

``exo hil`` runs it; ``exo run`` starts it beside the controller. It serves the bus until the
controller stops every node (NMT Stop to all), then writes ``hil.npz`` into ``--out``: the
ground truth per control cycle (biological moment, true shank angle, cable force and position
per leg) and the force-plate events (heel strikes, foot-offs) of each leg.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from firmware_py.canbus.transport import close_bus, open_bus
from hil.bus_node_set import HilNodeSet
from hil.rig import Rig

IDLE_TIMEOUT_S = 30.0  # no frame at all for this long: the controller is gone


def quiet_socketcand_client() -> None:
    """python-can's socketcand client logs a warning for every TCP read that ends mid-frame,
    which is normal on a busy stream; keep its real errors only."""
    logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)


def run_hil(
    can_spec: str | None,
    rig: Rig,
    out_dir: Path | None,
    realtime: bool = False,
    drive_od: Path | None = None,
    ready: Callable[[str], None] = lambda join: None,
    bus_log: Path | None = None,
) -> HilNodeSet:
    """Serve the bus ``can_spec`` until the controller stops the network. With
    ``serve:HOST:PORT`` this process is the hub (``socketcand_server``: ``bus_log`` records
    every frame); ``ready`` is told the bus others join."""
    quiet_socketcand_client()
    serving = (can_spec or "").startswith("serve:")
    if bus_log is not None and not serving:
        raise ValueError("--bus-log needs --can serve:HOST:PORT (this process is the hub)")
    extra = {"log_path": bus_log, "lockstep_log": not realtime} if serving else {}
    bus = open_bus(can_spec, **extra)
    stop = {"now": False}

    def on_term(signum, frame):  # orderly exit on SIGTERM: the log below is still written
        stop["now"] = True

    previous = signal.signal(signal.SIGTERM, on_term) if _main_thread() else None
    try:
        nodes = HilNodeSet(bus, rig, drive_od)
        nodes.kill_controller = kill_controller_named_on_stdin
        nodes.attach()
        ready(getattr(bus, "client_spec", None) or can_spec or "the configured bus")
        nodes.run(lambda: stop["now"], realtime=realtime, idle_timeout_s=IDLE_TIMEOUT_S)
        if out_dir is not None:
            write_truth(out_dir, nodes)
        return nodes
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        close_bus(bus)


def kill_controller_named_on_stdin() -> None:
    """``controller-kill``: SIGKILL to the controller process whose PID the one who started
    both (``exo run``) wrote on this process's standard input. In lock-step the controller
    is waiting for this SYNC's answers: it dies at the fault's onset exactly."""
    line = sys.stdin.readline().strip()
    if not line.isdigit():
        raise ValueError(f"controller-kill: no controller PID on standard input ({line!r})")
    os.kill(int(line), signal.SIGKILL)


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def write_truth(out_dir: Path, nodes: HilNodeSet) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    # uncompressed: compression halves the file (5 to 2.5 MB for 30 cycles) and took a
    # quarter of a second of every run
    arrays = nodes.truth.arrays(nodes.rig)
    arrays["fault_names"] = np.asarray([spec.text for spec, _ in nodes.injected], dtype=str)
    arrays["fault_onsets"] = np.asarray([t for _, t in nodes.injected], dtype=float)
    arrays["fault_effects"] = np.asarray(nodes.fault_effects(), dtype=float)
    np.savez(out_dir / "hil.npz", **arrays)

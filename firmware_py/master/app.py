"""The controller as a program: open the bus, boot the network, run, write its log.

This is what would run on the exoskeleton's embedded controller (``--can socketcan:can0``);
``exo controller`` is its command. Its outputs, in ``--out``:

* ``controller.npz``: every control cycle's signals per leg (desired and measured force, shank
  angle, command and its feedback and feedforward parts, mode);
* ``strides.json``: each leg's strides as the gait tracker saw them, with the profile in force;
* ``controller.json``: boot report, fault (if any) and loop timing.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import signal
import tempfile
import threading
import traceback
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path

import can
import canopen
import numpy as np

from firmware_py.canbus import busload, plan
from firmware_py.canbus.session_record import DEFAULT_MAX_BYTES, RecordedBus
from firmware_py.canbus.transport import close_bus, open_bus
from firmware_py.core.exo import SIDES, ExoController
from firmware_py.master import realtime as rt
from firmware_py.master.boot import BootError, NetworkBoot
from firmware_py.master.configuration import ConfigurationError
from firmware_py.master.runtime import ControllerMaster
from firmware_py.master.timing import report as timing_report
from firmware_py.params import ControllerParams
from firmware_py.replay import stride_json


@dataclasses.dataclass
class ControllerResult:
    fault: str | None
    simulated_s: float
    timing: dict
    boot: list[dict]
    loop_wall_s: float = 0.0  # wall-clock time of the SYNC loop alone
    #: the record's files that could not be written where asked (``write_outputs``)
    unwritten: list[str] = dataclasses.field(default_factory=list)


def boot_network(
    bus: can.BusABC,
    log: Callable[[str], None],
    realtime: bool = False,
    dcf_files: Mapping[str, str | Path] | None = None,
) -> list[dict]:
    """The boot sequence, reading the bus in this thread as the run loop does after it (in
    real time with the master's heartbeat on the wall clock meanwhile)."""
    network = canopen.Network(bus)
    reports = NetworkBoot(network, log=log, realtime=realtime, dcf_files=dcf_files).run()
    return [dataclasses.asdict(r) for r in reports]


def control_session(
    bus: can.BusABC,
    params: ControllerParams,
    duration_s: float,
    realtime: bool = False,
    scaling: plan.DriveScaling | None = None,
    log: Callable[[str], None] = print,
    started: Callable[[ControllerMaster], None] = lambda master: None,
    sync: str = "python",
    dcf_files: Mapping[str, str | Path] | None = None,
) -> tuple[ControllerMaster | None, ControllerResult]:
    """Boot the network on ``bus``, control for ``duration_s``, stop every node. The master
    (its trace and legs) is None when the boot failed. ``started`` is given the master once
    it exists (a caller that may never see this return: a killed controller in one process).
    ``sync``: in real time, who sends the SYNC (``ControllerMaster``)."""
    try:
        boot = boot_network(bus, log, realtime, dcf_files)
    except (BootError, ConfigurationError) as exc:
        log(f"boot failed: {exc}")
        return None, ControllerResult(f"boot: {exc}", 0.0, {}, [])
    master = ControllerMaster(
        bus,
        ExoController(params),
        scaling or plan.DriveScaling(),
        realtime=realtime,
        log=log,
        sync=sync,
    )
    started(master)
    try:
        with _signals_stop(master):
            master.run(lambda m: m.t >= duration_s, max_seconds=duration_s + 30.0)
    except Exception as exc:
        # the loop failed: the drives safe first, then the record (the caller writes it)
        master.emergency_stop()
        master.fault_reason = master.fault_reason or f"controller error: {exc!r}"
        log(f"FAULT: the control loop failed; drives disabled\n{traceback.format_exc()}")
    canopen.Network(bus).nmt.state = "STOPPED"  # end of run: every node to NMT Stopped
    result = ControllerResult(
        master.fault_reason or _leg_fault(master),
        master.t,
        master.timing.summary(),
        boot,
        master.loop_wall_s,
    )
    return master, result


@contextlib.contextmanager
def _signals_stop(master: ControllerMaster) -> Iterator[None]:
    """SIGINT and SIGTERM stop the run as a fault does: the drives to the safe state first,
    then the session ends normally and its log is written (the default handlers would end
    the process with the drives enabled and the log unwritten)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum: int, frame) -> None:
        master.request_stop(f"stopped by {signal.Signals(signum).name}")

    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def run_controller(
    can_spec: str | None,
    params: ControllerParams,
    duration_s: float,
    out_dir: Path | None,
    realtime: bool = False,
    scaling: plan.DriveScaling | None = None,
    log: Callable[[str], None] = print,
    bus_log: Path | None = None,
    bus_log_max_bytes: int = DEFAULT_MAX_BYTES,
    sync: str = "auto",
    dcf_files: Mapping[str, str | Path] | None = None,
) -> ControllerResult:
    """The controller program: open the bus, run a session, write its log into ``out_dir``;
    with ``bus_log``, every frame it sends and receives into that candump file as it goes
    (``firmware_py.canbus.session_record``, rotated at ``bus_log_max_bytes``). In real time
    the process asks for its priority, locked memory and receive buffer first, and the SYNC
    comes from the kernel where the bus has its timer (``sync``: auto, kernel or python);
    the timing report ends the log."""
    bus = open_bus(can_spec)
    recorded = None
    if bus_log is not None:
        bus = recorded = RecordedBus(bus, bus_log, bus_log_max_bytes)
    try:
        source = "python"
        if realtime:
            chosen = rt.choose_sync(bus, sync)  # a SYNC it cannot have: refused before all
            for line in rt.prepare(bus, sum(f.frames_per_s for f in busload.frame_table())):
                log(line)
            log(chosen.line)
            source = chosen.kind
        master, result = control_session(
            bus, params, duration_s, realtime, scaling, log, sync=source, dcf_files=dcf_files
        )
        if realtime:
            log(timing_report(result.timing))
        if out_dir is not None and master is not None:
            result.unwritten = write_outputs(out_dir, master, result)
    finally:
        close_bus(bus)
    if recorded is not None and recorded.failure is not None:
        result.unwritten.append(recorded.failure)
    for line in result.unwritten:
        log(f"controller log: {line}")
    return result


def write_outputs(out_dir: Path, master: ControllerMaster, result: ControllerResult) -> list[str]:
    """The session's record into ``out_dir``, after the drives are safe. A file that cannot
    be written there (a full disk, a read-only folder) is written to a fresh folder under the
    system's temporary directory instead; the partial file is removed. Returns one line per
    such file, naming it, the error and where it went: nothing is dropped silently."""
    strides = {
        side: [stride_json(s) for s in master.exo.legs[side].tracker.strides] for side in SIDES
    }
    arrays = master.trace.arrays()
    writers: dict[str, Callable[[Path], object]] = {
        # uncompressed: compression halves the file (5 to 2.5 MB for 30 cycles) and took a
        # quarter of a second of every run
        "controller.npz": lambda path: np.savez(path, **arrays),
        "strides.json": lambda path: path.write_text(json.dumps(strides, indent=1) + "\n"),
        "controller.json": lambda path: path.write_text(
            json.dumps(dataclasses.asdict(result), indent=1) + "\n"
        ),
    }
    problems: list[str] = []
    fallback: Path | None = None
    for name, write in writers.items():
        path = out_dir / name
        try:
            out_dir.mkdir(parents=True, exist_ok=True)
            write(path)
            continue
        except OSError as exc:
            error = exc.strerror or str(exc)
            with contextlib.suppress(OSError):
                path.unlink()  # no truncated file left for a reader to trust
        try:
            fallback = fallback or Path(tempfile.mkdtemp(prefix="exo-controller-"))
            write(fallback / name)
            where = f"written to {fallback / name} instead"
        except OSError as exc:
            where = f"and not to {fallback or tempfile.gettempdir()} either ({exc.strerror})"
        problems.append(f"{path}: {error}; {where}")
    return problems


def _leg_fault(master: ControllerMaster) -> str | None:
    """A fault one leg's supervisor found (a limit, a failed pretension), when the bus had none."""
    fault = master.exo.fault
    return str(fault) if fault is not None else None

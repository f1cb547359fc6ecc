"""The in-process engine: the real master and the real emulated nodes on one in-memory bus.

Everything a bus run has, in one thread: the HIL's node set (``hil.bus_node_set``: drives on
CiA 402, IMU and load-cell nodes, each a canopen ``LocalNode`` with its SDO server, NMT,
heartbeat and EMCY) and the controller's master (``firmware_py.master``: boot by SDO, NMT,
the SYNC loop, PDOs through the plan's codecs) share a ``MemoryWire``
(``firmware_py.canbus.memory_bus``). The master drives: each frame it sends is handed at once
to the node set, whose answers are queued for the master in the order a CAN bus would carry
them; a recorder on the same wire writes ``bus.log``. There is no thread and no second way of
stepping the controller: ``exo run --can virtual``, the whole-loop tests and every study run
this, and the same seed gives the same bus log, byte for byte, as the hub and SocketCAN runs.

``simulate`` is the in-memory form for studies: a run's traces and per-stride figures with no
files written.
"""

from __future__ import annotations

import itertools
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np

from firmware_py.canbus.memory_bus import MemoryBus, release_wire, wire
from firmware_py.canbus.recording import bus_logger
from firmware_py.core.exo import ExoController
from firmware_py.master.app import ControllerResult, control_session
from firmware_py.master.identify import Identification
from firmware_py.master.runtime import ControllerMaster
from firmware_py.params import ControllerParams
from firmware_py.replay import stride_json
from hil.bus_node_set import ORPHANED_RUN_S, HilNodeSet
from hil.rig import Rig
from jobs.metrics import leg_strides, summarize
from jobs.options import RunOptions, controller_params, make_rig

_runs = itertools.count()
#: a controller's session on the master's bus: what it leaves (its master, its result)
Session = Callable[[can.BusABC], tuple]


class EngineError(RuntimeError):
    """An emulated node crashed during the run (the exception is chained)."""


class ControllerKilled(BaseException):
    """``controller-kill`` in one process: raised from the HIL's handling of a SYNC up
    through the master's ``send``, it ends the controller's session where it is with nothing
    more sent, as SIGKILL would (a BaseException: the master's own handlers, which would
    stop the drives, do not catch it)."""


def _kill() -> None:
    raise ControllerKilled


@dataclass
class EngineRun:
    """What one engine run leaves: the master, the node set (with the rig and its truth)."""

    master: ControllerMaster | None  # None when the boot failed
    nodes: HilNodeSet
    result: ControllerResult | Identification  # the session's: a control run's by default
    frames: int  # frames carried by the bus
    wall_s: float

    @property
    def rig(self) -> Rig:
        return self.nodes.rig


def run_engine(
    rig: Rig,
    params: ControllerParams,
    duration_s: float,
    realtime: bool = False,
    drive_od: Path | None = None,
    log_path: Path | None = None,
    log: Callable[[str], None] = lambda _: None,
    prepare: Callable[[HilNodeSet], None] | None = None,
    session: Session | None = None,
) -> EngineRun:
    """Boot, control for ``duration_s`` (simulated in lock-step), stop; ``bus.log`` at
    ``log_path`` if given. ``prepare`` sees the node set before it powers on (tests);
    ``session`` replaces the control session (``exo identify``'s excitation)."""
    channel = f"engine-{os.getpid()}-{next(_runs)}"
    medium = wire(channel)
    recorder = None
    logger: can.Listener | None = None
    if log_path is not None:
        recorder = MemoryBus(channel)
        logger = bus_logger(str(log_path), lockstep=not realtime)
        recorder.add_listener(logger)
    hil_bus = MemoryBus(channel)
    nodes = HilNodeSet(hil_bus, rig, drive_od)
    if prepare is not None:
        prepare(nodes)
    hil_bus.add_listener(nodes)
    nodes.kill_controller = _kill
    master_bus = MemoryBus(channel)
    started = time.perf_counter()
    kept: list[ControllerMaster] = []
    try:
        nodes.attach()  # power-on: the boot-up frames, as the HIL process sends them on start
        try:
            if session is None:
                master, result = control_session(
                    master_bus, params, duration_s, realtime, log=log, started=kept.append
                )
            else:
                master, result = session(master_bus)
        except ControllerKilled:  # nothing more from the controller: its session is gone
            (master,) = kept
            log(f"controller killed at t = {master.t:.3f} s (controller-kill)")
            result = ControllerResult("killed (controller-kill)", master.t, {}, [])
            nodes.run_alone(ORPHANED_RUN_S)  # the drives on their own, as the HIL does
    finally:
        for bus in (master_bus, hil_bus, recorder):
            if bus is not None:
                bus.shutdown()
        if logger is not None:
            logger.stop()
        release_wire(channel)
    if hil_bus.failures:
        _, exc = hil_bus.failures[0]
        raise EngineError(f"the HIL's node set crashed: {exc!r}") from exc
    return EngineRun(master, nodes, result, medium.frames, time.perf_counter() - started)


@dataclass
class Simulation:
    """A run in memory: the controller's and the rig's traces, as ``controller.npz`` and
    ``hil.npz`` store them, and the per-stride figures of ``jobs.metrics``."""

    run: EngineRun
    params: ControllerParams
    gait_cycles: int
    ctrl: dict[str, np.ndarray] = field(init=False)
    truth: dict[str, np.ndarray] = field(init=False)

    def __post_init__(self) -> None:
        master = self.run.master
        if master is None:
            raise EngineError(f"the run did not start: {self.run.result.fault}")
        self.ctrl = master.trace.arrays()
        self.truth = self.run.nodes.truth.arrays(self.run.rig)

    @property
    def exo(self) -> ExoController:
        assert self.run.master is not None
        return self.run.master.exo

    @property
    def rig(self) -> Rig:
        return self.run.rig

    @property
    def fault(self) -> str | None:
        return self.run.result.fault

    def strides(self, side: str) -> list[dict]:
        records = [stride_json(s) for s in self.exo.legs[side].tracker.strides]
        return leg_strides(
            self.ctrl,
            self.truth,
            records,
            side,
            self.params.amplitude_n,
            self.gait_cycles,
            self.params.supervisor.max_speed_mm_s,
        )

    def summary(self, side: str) -> dict:
        return summarize(self.strides(side))


def simulate(opts: RunOptions, params: ControllerParams | None = None) -> Simulation:
    """One lock-step run of ``opts`` in this process, with no files; ``params`` replaces the
    controller's configured parameters (parameter studies)."""
    rig = make_rig(opts)
    params = params or controller_params(opts)
    run = run_engine(rig, params, rig.end_s, drive_od=opts.vendor_dcf)
    return Simulation(run, params, opts.gait_cycles)

"""Where a lock-step cycle's time goes: exclusive wall time per kind of work.

A benchmark's tool, not part of a run. ``CycleAccounting.install`` wraps the functions that
do each kind of work, class by class, for the duration of one run:

* **core**: the control core (``ExoController.step`` and ``on_imu``);
* **plant**: the rig's physics (the person, the cables and motors, the sensors' sampling);
* **bus**: the in-memory bus itself (carrying frames, queues);
* **recording**: the bus log, the controller's trace, the rig's ground truth;
* **canopen**: everything else, which is the CANopen work of both sides: the master's cycle
  (its PDO codecs, supervision, SYNC), the emulated nodes (SDO, NMT, heartbeat, the PDO
  engine, CiA 402) and the ``canopen`` and ``python-can`` code under them.

Each wrapper charges the time since the last boundary to the category on top of a stack, so
nested work is counted once, where it is done. The wrappers cost about a microsecond per call,
which the categories absorb: the shares are what to read, the instrumented run is slower than
a plain one (``exo bench`` measures the speed on a plain run).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from firmware_py.canbus.memory_bus import MemoryBus, MemoryWire
from firmware_py.canbus.recording import SimTimeLogWriter
from firmware_py.core.exo import ExoController
from firmware_py.core.supervisor import Mode
from firmware_py.master.runtime import ControllerMaster
from firmware_py.master.trace import CycleTrace
from hil.bus_node_set import HilNodeSet
from hil.plant.sensors import LegImu
from hil.rig import LegWorld, Rig
from hil.truth import TruthRecorder

CATEGORIES = ("core", "plant", "canopen", "bus", "recording")
BASE = "canopen"

#: (class, method, category): what is charged where.
INSTRUMENTED: tuple[tuple[type, str, str], ...] = (
    (ExoController, "step", "core"),
    (ExoController, "on_imu", "core"),
    (Rig, "advance", "plant"),
    (LegWorld, "drive_step", "plant"),
    (LegImu, "arrivals", "plant"),
    (LegWorld, "load_cell_force", "plant"),
    (MemoryWire, "deliver", "bus"),
    (MemoryBus, "send", "bus"),
    (MemoryBus, "recv", "bus"),
    (HilNodeSet, "on_message_received", "canopen"),
    (SimTimeLogWriter, "on_message_received", "recording"),
    (TruthRecorder, "record", "recording"),
    (CycleTrace, "record", "recording"),
)


class CycleAccounting:
    """Exclusive time per category, and per-cycle samples of the core and the plant."""

    def __init__(self) -> None:
        self.totals_ns = dict.fromkeys(CATEGORIES, 0)
        self.core_cycles_us: list[float] = []  # per assisted cycle, both legs
        self.plant_cycles_us: list[float] = []
        self.all_core_cycles_us: list[float] = []  # per cycle, whatever the legs do
        self.all_plant_cycles_us: list[float] = []
        self._stack = [BASE]
        self._last = time.perf_counter_ns()
        self._mark = (0, 0)

    def _enter(self, category: str) -> None:
        now = time.perf_counter_ns()
        self.totals_ns[self._stack[-1]] += now - self._last
        self._stack.append(category)
        self._last = now

    def _exit(self) -> None:
        now = time.perf_counter_ns()
        self.totals_ns[self._stack.pop()] += now - self._last
        self._last = now

    def _wrap(self, fn: Callable, category: str) -> Callable:
        @functools.wraps(fn)
        def timed(*args, **kwargs):
            self._enter(category)
            try:
                return fn(*args, **kwargs)
            finally:
                self._exit()

        return timed

    def _cycle_mark(self, master: ControllerMaster) -> None:
        """At the start of each master cycle: the last cycle's core and plant time."""
        core, plant = self.totals_ns["core"], self.totals_ns["plant"]
        core_us, plant_us = (core - self._mark[0]) / 1000.0, (plant - self._mark[1]) / 1000.0
        self.all_core_cycles_us.append(core_us)
        self.all_plant_cycles_us.append(plant_us)
        if all(leg.mode is Mode.ASSIST for leg in master.exo.legs.values()):
            self.core_cycles_us.append(core_us)
            self.plant_cycles_us.append(plant_us)
        self._mark = (core, plant)

    @contextmanager
    def install(self) -> Iterator[CycleAccounting]:
        """The wrappers in place for the block (every instance of the classes), then gone."""
        originals = [(cls, name, cls.__dict__[name]) for cls, name, _ in INSTRUMENTED]
        collect = ControllerMaster._collect
        accounting = self

        def marked_collect(master: ControllerMaster) -> None:
            accounting._cycle_mark(master)
            collect(master)

        try:
            for cls, name, category in INSTRUMENTED:
                setattr(cls, name, self._wrap(cls.__dict__[name], category))
            ControllerMaster._collect = marked_collect  # type: ignore[method-assign]
            self._last = time.perf_counter_ns()
            yield self
            self._exit_to_base()
        finally:
            for cls, name, original in originals:
                setattr(cls, name, original)
            ControllerMaster._collect = collect  # type: ignore[method-assign]

    def _exit_to_base(self) -> None:
        now = time.perf_counter_ns()
        self.totals_ns[self._stack[-1]] += now - self._last
        self._last = now

    def percent(self) -> dict[str, float]:
        total = sum(self.totals_ns.values()) or 1
        return {k: 100.0 * v / total for k, v in self.totals_ns.items()}

"""The HIL's bus side: all emulated nodes of the plan on one bus, driven frame by frame.

Each frame is dispatched as it comes; nothing blocks, because the node side of CANopen only
ever answers. Two ways to be driven: ``run`` reads a bus in its own loop (``exo hil``, a
process on SocketCAN or the hub), or the node set is a python-can ``Listener`` that the
in-memory bus of the in-process engine calls with each frame (``jobs.engine``).

A SYNC advances simulated time by one control period and steps, in this order: the person
(``hil.rig``), the drives (which apply the command RPDO and move the cables), then the sensor
nodes, IMUs before the load cell. The load-cell TPDO is therefore the last frame of each
cycle, which the lock-step master may rely on.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from importlib import resources
from pathlib import Path

import can
import canopen

from firmware_py.canbus import plan
from hil.faults import (
    IMPOSSIBLE_FORCE_N,
    IMU_DRIFT_DEG_S,
    IMU_DROPOUT_SHARE,
    STUMBLE_S,
    FaultSpec,
)
from hil.link import Link
from hil.nodes.base import EmulatedNode
from hil.nodes.drive import DriveEmulator
from hil.nodes.sensors import ImuNode, LoadCellNode
from hil.rig import SIDES, Rig
from hil.truth import TruthRecorder

SDO_REQUEST_BASE = 0x600
#: no SYNC for this long (wall clock) after SYNCs had come: the controller is gone mid-run
#: (a normal end stops the network first; longer than the 2 s a lock-step master waits for a
#: missing PDO before it trips); the rig then runs on alone for ORPHANED_RUN_S
ORPHANED_AFTER_S = 3.0
ORPHANED_RUN_S = 1.0
NO_NODES: tuple[EmulatedNode, ...] = ()  # a frame no node takes (telemetry, profiles)


def project_eds(name: str) -> Path:
    return Path(str(resources.files("firmware_py") / "eds" / name))


class HilNodeSet(can.Listener):
    """Drives, IMU nodes and the load-cell node of the plan, on one bus."""

    def __init__(self, bus: can.BusABC, rig: Rig, drive_od: Path | None = None) -> None:
        self.bus = bus
        self.rig = rig
        # the nodes send through the link, where faults of the bus are injected (hil.link)
        self.link = Link(bus, seed=rig.config.seed)
        self.network = canopen.Network(self.link)  # no notifier: frames are dispatched in run()
        legs = rig.legs  # each node's port into the physics: its leg's (LegWorld, LegImu)
        drive_od = drive_od or project_eds("exo_drive.eds")
        motor = rig.config.device.drive
        self.drives = {
            s: DriveEmulator(
                plan.drive(s),
                drive_od,
                legs[s],
                serial=100 + i,
                current_limit_a=motor.current_limit_a,
            )
            for i, s in enumerate(SIDES)
        }
        self.imus = {
            s: ImuNode(plan.imu(s), project_eds("exo_imu.eds"), legs[s].imu, serial=200 + i)
            for i, s in enumerate(SIDES)
        }
        self.loadcell = LoadCellNode(
            plan.node("loadcell"),
            project_eds("exo_loadcell.eds"),
            (legs["left"], legs["right"]),
            serial=300,
        )
        # Step order within a SYNC: drives, IMUs, then the load cell (see the module docstring).
        self.nodes: list[EmulatedNode] = [*self.drives.values(), *self.imus.values(), self.loadcell]
        # COB-ID -> the nodes that take it (RPDOs, consumed heartbeats), in step order; rebuilt
        # when a node's PDO or heartbeat configuration changes
        self._routes: dict[int, list[EmulatedNode]] | None = None
        for n in self.nodes:
            n.on_config_change = self._forget_routes
        self.sync_count = 0
        self.t = 0.0
        self.dt = 1.0 / plan.CONTROL_RATE_HZ
        self.frames = 0
        self.stop_requested = False  # NMT Stop to all nodes: the controller ended the run
        #: frames a node failed on, with the error: none is expected (the fuzz test holds the
        #: nodes to it); one is reported and the rig serves on, as the other nodes would
        self.problems: list[str] = []
        self.truth = TruthRecorder()
        self.orphaned_at: float | None = None  # when the rig went on without its controller
        self._due_faults = sorted(rig.config.faults, key=lambda f: f.onset_s)
        self.injected: list[tuple[FaultSpec, float]] = []  # each fault and when it began
        #: a fault's first effect, where it comes after the onset (the first frame a lossy
        #: bus lost), by the fault's index in ``injected``
        self.effects: dict[int, float] = {}
        self._probes: list[tuple[int, Callable[[], bool]]] = []  # effects still to come
        #: ``controller-kill``: what kills the controller (the HIL process: SIGKILL to its
        #: process; the in-process engine: the end of its session); None: not available
        self.kill_controller: Callable[[], None] | None = None

    def attach(self) -> None:
        """Power on: every node sends its boot-up frame and enters Pre-operational."""
        for n in self.nodes:
            n.attach(self.network)

    def on_message_received(self, msg: can.Message) -> None:
        """Every frame on the bus (python-can's listener entry, called once per frame)."""
        if msg.is_error_frame or msg.is_remote_frame:
            return
        self.frames += 1
        if not self.link.passes(msg):
            return  # lost on the way to the nodes (a fault of the bus)
        cob = msg.arbitration_id
        if cob == plan.SYNC_COB_ID:
            self.on_sync()
        elif cob == plan.NMT_COB_ID or SDO_REQUEST_BASE < cob <= SDO_REQUEST_BASE + 0x7F:
            data = bytes(msg.data)
            self.network.notify(cob, data, msg.timestamp)
            if cob == plan.NMT_COB_ID and data[:2] == b"\x02\x00":
                self.stop_requested = True
        else:
            for n in self._route(cob):
                if not n.bus_off:
                    n.on_frame(cob, msg.data)  # a node copies what it keeps

    def _problem(self, msg: can.Message, exc: Exception) -> None:
        text = f"{msg.arbitration_id:03X}#{bytes(msg.data).hex().upper()}: {exc!r}"
        self.problems.append(text)
        if len(self.problems) <= 10:
            print(f"HIL: a node failed on frame {text}", file=sys.stderr, flush=True)

    def _forget_routes(self) -> None:
        self._routes = None

    def _route(self, cob: int) -> Sequence[EmulatedNode]:
        routes = self._routes
        if routes is None:
            routes = {}
            for n in self.nodes:
                for listened in n.listened_cob_ids():
                    routes.setdefault(listened, []).append(n)
            self._routes = routes
        return routes.get(cob, NO_NODES)

    def on_sync(self) -> None:
        self.sync_count += 1
        self.t = self.sync_count * self.dt
        self.link.on_sync(self.t)
        if self._due_faults and self._due_faults[0].onset_s <= self.t + 1e-9:
            self._inject_due()
        self.rig.advance(self.t)
        if self._probes:
            self._probe_effects()
        if self.link.sync_lost():  # the nodes never saw it: their clocks and devices go on
            for n in self.nodes:
                n.advance(self.t)
                n.device_step(self.t)
        else:
            for n in self.nodes:
                n.on_sync(self.t)
        self.truth.record(self.rig, self.t)

    def _inject_due(self) -> None:
        while self._due_faults and self._due_faults[0].onset_s <= self.t + 1e-9:
            spec = self._due_faults.pop(0)
            self.injected.append((spec, self.t))
            index = len(self.injected) - 1
            if spec.name == "bus-loss":
                self.link.on_first_loss = lambda t, i=index: self.effects.setdefault(i, t)
            elif spec.name == "stumble":
                leg = self.rig.person.legs[spec.target]
                self._probes.append((index, lambda leg=leg: leg.held(self.t)))
            self.inject(spec)

    def fault_effects(self) -> list[float]:
        """Each injected fault's first effect, NaN where it is its onset."""
        return [self.effects.get(i, math.nan) for i in range(len(self.injected))]

    def _probe_effects(self) -> None:
        """The first period each pending effect shows (a stumble's catch)."""
        for index, shows in list(self._probes):
            if shows():
                self.effects[index] = self.t
                self._probes.remove((index, shows))

    def inject(self, spec: FaultSpec) -> None:
        """One fault of ``hil.faults``, now, where it arises: a node, its device, the wire, the
        person, or the controller's process."""
        name, target = spec.name, spec.target
        if name == "drive-emcy":
            self.drives[target].inject_fault()
        elif name == "drive-heartbeat":
            self.drives[target].heartbeat_muted = True
        elif name == "drive-stall":
            self.rig.legs[target].jammed = True
        elif name == "bus-off":
            self._node(target).go_bus_off()
        elif name == "bus-loss":
            self.link.lose(spec.value)
        elif name == "bus-burst":
            self.link.silence(spec.value)
        elif name == "bus-latency":
            self.link.delay(spec.value)
        elif name == "pdo-corrupt":
            self.link.truncate({p.cob_id for p in plan.PDOS if p.producer == target})
        elif name == "babbling-node":
            self.link.babble()
        elif name == "loadcell-saturate":
            self.loadcell.saturated.add(SIDES.index(target) + 1)
        elif name == "loadcell-open":
            self.loadcell.stuck_n[SIDES.index(target) + 1] = 0.0
        elif name == "loadcell-impossible":
            self.loadcell.stuck_n[SIDES.index(target) + 1] = IMPOSSIBLE_FORCE_N
        elif name == "imu-freeze":
            self.imus[target].frozen = True
        elif name == "imu-dropout":
            self.imus[target].drop_share = IMU_DROPOUT_SHARE
        elif name == "imu-drift":
            self.rig.legs[target].imu.start_drift(IMU_DRIFT_DEG_S, self.t)
        elif name == "controller-kill":
            if self.kill_controller is None:
                raise ValueError("controller-kill: this rig has no controller process to kill")
            self.kill_controller()
        elif name == "stumble":
            self.rig.person.stumble(target, self.t, STUMBLE_S)
        elif name == "stand-still":
            self.rig.person.stand_still(self.t)
        elif name == "walk-backward":
            self.rig.person.walk_backward(self.t)
        else:
            raise ValueError(f"no injection for fault {name!r}")

    def _node(self, name: str) -> EmulatedNode:
        return next(n for n in self.nodes if n.name == name)

    def run_alone(self, duration_s: float) -> None:
        """The world without its controller: the person walks on and every device runs on
        its own clock for ``duration_s`` of simulated time, with no SYNC (so no synchronous
        PDO goes out; heartbeats and EMCYs do), so that what the drives do by themselves
        (their heartbeat consumers, 0x6007) plays out and the truth records it."""
        self.orphaned_at = self.t
        for _ in range(round(duration_s / self.dt)):
            self.t += self.dt
            self.link.on_sync(self.t)
            self.rig.advance(self.t)
            for n in self.nodes:
                n.advance(self.t)
                n.device_step(self.t)
            self.truth.record(self.rig, self.t)

    def advance_idle(self, t: float) -> None:
        """Real time without SYNCs: the nodes' clocks still run (heartbeats, consumers)."""
        for n in self.nodes:
            n.advance(t)

    def run(
        self,
        should_stop: Callable[[], bool],
        realtime: bool = False,
        idle_timeout_s: float | None = None,
    ) -> None:
        """Serve the bus until ``should_stop()`` or ``idle_timeout_s`` without any frame."""
        last_frame = time.monotonic()
        wall_at_last_sync = time.monotonic()
        t_at_last_sync = self.t
        while not should_stop() and not self.stop_requested:
            msg = self.bus.recv(0.05)
            now = time.monotonic()
            if msg is None:
                if idle_timeout_s is not None and now - last_frame > idle_timeout_s:
                    return
                if self.sync_count and now - wall_at_last_sync > ORPHANED_AFTER_S:
                    self.run_alone(ORPHANED_RUN_S)  # the controller is gone mid-run
                    return
                if realtime and self.sync_count:
                    # the SYNC stream stopped: the nodes' clocks run on from the last SYNC, so
                    # the drives notice a controller that died (before the first SYNC, during
                    # boot, there is no stream to lose)
                    self.advance_idle(t_at_last_sync + (now - wall_at_last_sync))
                continue
            last_frame = now
            try:
                self.on_message_received(msg)
            except Exception as exc:  # no frame may take the whole rig down
                self._problem(msg, exc)
            if msg.arbitration_id == plan.SYNC_COB_ID:
                wall_at_last_sync, t_at_last_sync = now, self.t

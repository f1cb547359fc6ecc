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

import sys
import time
from collections.abc import Callable
from importlib import resources
from pathlib import Path

import can
import canopen

from firmware_py.canbus import plan
from hil.faults import IMPOSSIBLE_FORCE_N, IMU_DROPOUT_SHARE, FaultSpec
from hil.nodes.base import EmulatedNode
from hil.nodes.drive import DriveEmulator
from hil.nodes.sensors import ImuNode, LoadCellNode
from hil.plant.sensors import ImuSample
from hil.rig import SIDES, Rig
from hil.truth import TruthRecorder

SDO_REQUEST_BASE = 0x600
#: no SYNC for this long (wall clock) after SYNCs had come: the controller is gone mid-run
#: (a normal end stops the network first; longer than the 2 s a lock-step master waits for a
#: missing PDO before it trips); the rig then runs on alone for ORPHANED_RUN_S
ORPHANED_AFTER_S = 3.0
ORPHANED_RUN_S = 1.0


def project_eds(name: str) -> Path:
    return Path(str(resources.files("firmware_py") / "eds" / name))


class RigPorts:
    """Connects the emulated nodes to the rig's physics."""

    def __init__(self, rig: Rig) -> None:
        self.rig = rig

    def drive_port(self, side: str):
        return self.rig.legs[side]  # LegWorld.drive_step is the drive's CablePort

    def imu_arrivals(self, side: str, t: float) -> list[ImuSample]:
        return self.rig.legs[side].imu_arrivals(t)

    def load_cell_force(self, side: str, t: float) -> float:
        return self.rig.legs[side].load_cell_force()


class HilNodeSet(can.Listener):
    """Drives, IMU nodes and the load-cell node of the plan, on one bus."""

    def __init__(self, bus: can.BusABC, rig: Rig, drive_od: Path | None = None) -> None:
        self.bus = bus
        self.rig = rig
        self.network = canopen.Network(bus)  # no notifier: frames are dispatched in run()
        ports = RigPorts(rig)
        drive_od = drive_od or project_eds("exo_drive.eds")
        motor = rig.config.device.drive
        self.drives = {
            s: DriveEmulator(
                plan.drive(s),
                drive_od,
                ports.drive_port(s),
                serial=100 + i,
                current_limit_a=motor.current_limit_a,
            )
            for i, s in enumerate(SIDES)
        }
        self.imus = {
            s: ImuNode(plan.imu(s), project_eds("exo_imu.eds"), ports, serial=200 + i)
            for i, s in enumerate(SIDES)
        }
        self.loadcell = LoadCellNode(
            plan.node("loadcell"), project_eds("exo_loadcell.eds"), ports, serial=300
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

    def attach(self) -> None:
        """Power on: every node sends its boot-up frame and enters Pre-operational."""
        for n in self.nodes:
            n.attach(self.network)

    def dispatch(self, msg: can.Message) -> None:
        if msg.is_error_frame or msg.is_remote_frame:
            return
        self.frames += 1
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

    def _route(self, cob: int) -> list[EmulatedNode]:
        routes = self._routes
        if routes is None:
            routes = {}
            for n in self.nodes:
                for listened in n.listened_cob_ids():
                    routes.setdefault(listened, []).append(n)
            self._routes = routes
        return routes.get(cob, [])

    def on_message_received(self, msg: can.Message) -> None:
        self.dispatch(msg)

    def on_sync(self) -> None:
        self.sync_count += 1
        self.t = self.sync_count * self.dt
        if self._due_faults and self._due_faults[0].onset_s <= self.t + 1e-9:
            self._inject_due()
        self.rig.advance(self.t)
        for n in self.nodes:
            n.on_sync(self.t)
        self.truth.record(self.rig, self.t)

    def _inject_due(self) -> None:
        while self._due_faults and self._due_faults[0].onset_s <= self.t + 1e-9:
            spec = self._due_faults.pop(0)
            self.inject(spec)
            self.injected.append((spec, self.t))

    def inject(self, spec: FaultSpec) -> None:
        """One fault of ``hil.faults``, now."""
        if spec.name == "drive-emcy":
            self.drives[spec.target].inject_fault()
        elif spec.name == "drive-heartbeat":
            self.drives[spec.target].heartbeat_muted = True
        elif spec.name == "bus-off":
            next(n for n in self.nodes if n.name == spec.target).go_bus_off()
        elif spec.name == "loadcell-saturate":
            self.loadcell.saturated.add(SIDES.index(spec.target) + 1)
        elif spec.name == "loadcell-impossible":
            self.loadcell.stuck_n[SIDES.index(spec.target) + 1] = IMPOSSIBLE_FORCE_N
        elif spec.name == "imu-freeze":
            self.imus[spec.target].frozen = True
        elif spec.name == "imu-dropout":
            self.imus[spec.target].drop_share = IMU_DROPOUT_SHARE
        else:
            raise ValueError(f"no injection for fault {spec.name!r}")

    def run_alone(self, duration_s: float) -> None:
        """The world without its controller: the person walks on and every device runs on
        its own clock for ``duration_s`` of simulated time, with no SYNC (so no synchronous
        PDO goes out; heartbeats and EMCYs do), so that what the drives do by themselves
        (their heartbeat consumers, 0x6007) plays out and the truth records it."""
        self.orphaned_at = self.t
        for _ in range(round(duration_s / self.dt)):
            self.t += self.dt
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
                self.dispatch(msg)
            except Exception as exc:  # no frame may take the whole rig down
                self._problem(msg, exc)
            if msg.arbitration_id == plan.SYNC_COB_ID:
                wall_at_last_sync, t_at_last_sync = now, self.t

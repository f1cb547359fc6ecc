"""The controller's run loop on the bus: one event-driven cycle per SYNC.

**Why one loop, not Data File S2's three threads.** The paper's controller shares variables
between an IMU thread (100 Hz), a load-cell thread and a control thread (1 kHz). On CANopen the
SYNC already is most of that schedule: every SYNC the drives and the load-cell amplifier sample
and send their TPDOs; the IMU nodes send each sample as it arrives, on their own clock. So the
master sends the SYNC, collects the cycle's TPDOs, feeds any IMU sample that came to the gait
tracker (the IMU thread's work) and the feedback to the control law (the control thread's), and
answers with the command RPDO before the next SYNC. One thread, no locks, and the same code
runs in lock-step (the next SYNC goes out as soon as the cycle is done, and simulated time is
the SYNC count) and in real time (the SYNC goes out on the wall clock and late TPDOs are
missed deadlines).

Supervision each cycle: heartbeat loss (simulated time), a node's boot-up frame mid-run, EMCY,
a drive statusword outside Operation enabled, a TPDO missing beyond its deadline. Any of them
trips both legs (zero velocity, controlword Disable voltage: the motors go free and the cables
slack) and records which node and why.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable

import can
from canopen.emcy import EmcyError

from firmware_py.canbus import cia402, plan
from firmware_py.canbus.cia402 import (
    FAULT,
    OPERATION_ENABLED,
    READY_TO_SWITCH_ON,
    SWITCH_ON_DISABLED,
    SWITCHED_ON,
    Command,
)
from firmware_py.canbus.codec import CODECS
from firmware_py.canbus.frame import DataFrame
from firmware_py.canbus.memory_bus import MemoryBus
from firmware_py.core.angles import ImuReading
from firmware_py.core.exo import SIDES, ExoController
from firmware_py.core.gait_events import FOOT_CONTACT
from firmware_py.core.leg import HOLD_BEFORE_CALIBRATION, DriveFeedback, LegCommand
from firmware_py.core.stall import StallMonitor
from firmware_py.core.supervisor import Mode
from firmware_py.core.zeroing import StandingZeroing
from firmware_py.master.realtime import SlackCollector
from firmware_py.master.timing import MISSED_PERIOD_FACTOR, TimingStats
from firmware_py.master.trace import CycleTrace

MODE_CODES = {m: i for i, m in enumerate(Mode)}
CONTROLLER_HEARTBEAT_SYNCS = plan.heartbeat_ms(plan.CONTROLLER) * plan.CONTROL_RATE_HZ // 1000
LOCKSTEP_DEADLINE_S = 2.0  # wall clock allowed for a cycle's TPDOs in lock-step
NOT_COMING = "(in memory: it will not come)"  # why a missing TPDO is not waited for
REALTIME_MISSED_CYCLES = 10  # real time: a TPDO older than this many SYNCs (10 ms) is a fault
# Real time: how long after its SYNC the cycle waits for that SYNC's TPDOs before it computes
# with the latest ones it has (the previous cycle's), leaving the rest of the period (the
# control step takes ~0.15 ms) for the command to reach the drives before the next SYNC. Over
# the local hub on 2 cores, 0.6 ms left 19 % of the cycles on stale feedback, 0.75 ms 5 %.
REALTIME_FEEDBACK_WAIT_S = 0.00075
# kernel-timed SYNC: a SYNC not seen for this long means the broadcast manager stopped (or the
# bus did): the run trips as on any lost node
KERNEL_SYNC_TIMEOUT_S = 0.05
# at the end of a run: SYNCs until every drive's statusword has shown its motor unpowered and
# both load cells the cable slack for this many in a row; after a trip: SAFE_STATE_MAX_S of
# SYNCs: a drive that went silent is stopped by its own reaction (0x6007, its heartbeat
# consumer), and the SYNCs (simulated time in lock-step) give it the time to; issue 12: the
# master ends within 0.5 s
SAFE_STATE_SYNCS = 20
SAFE_STATE_MAX_S = 0.45
# an IMU frame the same as the one before, to the last bit, twice in a row: a frozen sensor
# (its noise, 10 bits and more on every field here, makes a true repeat of all four fields
# about a one-in-a-million event, and two in a row never happen)
FROZEN_IMU_REPEATS = 2
# a load-cell channel that reads the same, to the bit, this many times in a row: an open
# bridge or a dead amplifier (a live channel's noise is 1.5 bits and more between samples on
# every device of the rig's spread, a repeat one time in four at worst: 19 repeats in a row
# are a one-in-10^11 event); it is caught within 20 ms
FROZEN_FORCE_REPEATS = 19
SLACK_FORCE_N = 5.0
UNPOWERED = (SWITCH_ON_DISABLED, READY_TO_SWITCH_ON, SWITCHED_ON, FAULT)
# the cycle's two controlwords, as ints: an IntEnum member read from its class costs 65 ns on
# CPython 3.11 (``firmware_py.core.supervisor`` says why), ``int()`` of one a call more
ENABLE_WORD = int(Command.ENABLE_OPERATION)
DISABLE_WORD = int(Command.DISABLE_VOLTAGE)


class ControllerMaster:
    """Boots the network, then runs the bilateral controller SYNC by SYNC."""

    # Slotted: past 30 instance attributes CPython 3.11 no longer specialises a class's
    # attribute and method loads, and the cycle reads these every millisecond (with
    # LegController's slots 2 % of a lock-step cycle, counted). A misspelt one is an error.
    # fmt: off
    __slots__ = (
        "_cmd_cob", "_controlword", "_fb_cob", "_feedback_fields", "_force_last",
        "_force_repeats", "_force_scales", "_gc", "_heartbeat_seen", "_heartbeat_sent_at",
        "_heartbeat_timeout", "_imu_cob", "_imu_last", "_imu_repeats", "_in_memory",
        "_last_feedback", "_last_profile_t", "_last_seen", "_last_sync_stamp", "_length",
        "_next_heartbeat_check", "_pending_events", "_position", "_profiles_sent", "_required",
        "_required_unpack", "_speed", "_stall", "_stop_request", "_sync_msg",
        "_sync_seen_at", "_sync_task", "_syncs_pending", "bus", "dt", "exo", "fault_reason",
        "kernel_sync", "log", "loop_wall_s", "realtime", "scaling", "sync_count", "t", "timing",
        "trace", "zeroing",
    )
    # fmt: on

    def __init__(
        self,
        bus: can.BusABC,
        exo: ExoController,
        scaling: plan.DriveScaling,
        realtime: bool = False,
        log: Callable[[str], None] = lambda _: None,
        sync: str = "python",
    ) -> None:
        """``sync``: in real time, ``"python"`` (the master sends each SYNC on its clock) or
        ``"kernel"`` (SocketCAN's broadcast manager sends them, ``send_periodic``; each cycle
        starts when its SYNC comes back). Lock-step always sends its own: it is the clock."""
        self.bus = bus
        #: the in-memory bus's receive queue (``MemoryBus.queued``), read directly in lock-step;
        #: None on any other bus, or one behind a proxy (a recording one must see each frame)
        self._in_memory = bus.queued if isinstance(bus, MemoryBus) and not realtime else None
        self.exo = exo
        self.scaling = scaling
        self.realtime = realtime
        self.log = log
        self.dt = 1.0 / plan.CONTROL_RATE_HZ
        self.sync_count = 0
        self.t = 0.0
        self.trace = CycleTrace()
        self.kernel_sync = realtime and sync == "kernel"
        self.timing = TimingStats(sync_source="kernel" if self.kernel_sync else "python")
        self._sync_task: can.broadcastmanager.CyclicSendTaskABC | None = None
        self._syncs_pending = 0  # kernel SYNCs seen, not yet begun as a cycle
        self._heartbeat_sent_at = 0  # the SYNC count of the master's last heartbeat
        self._gc = SlackCollector()  # real time: the collector runs between cycles
        self._last_sync_stamp: float | None = None
        self._sync_seen_at = 0.0  # perf_counter when the cycle's SYNC went out or came in
        self.loop_wall_s = 0.0
        self.fault_reason: str | None = None
        self.zeroing = StandingZeroing(dict(plan.IMU_MOUNTING_SIGN))
        #: this SYNC's required TPDOs (both drives', the load cells'), each as its raw integers:
        #: decoded once, as it arrives (the supervision and the feedback both read them)
        self._feedback_fields: dict[int, tuple[int, ...]] = {}
        self._last_seen: dict[int, int] = {}
        self._heartbeat_seen: dict[int, int] = {}  # node id -> the SYNC count it was seen at
        # each node's heartbeat consumer time, in SYNCs (integers: float seconds drift by a
        # period), by the installed plan's node IDs
        self._heartbeat_timeout = {
            n.node_id: plan.heartbeat_consumer_ms(n) * plan.CONTROL_RATE_HZ // 1000
            for n in plan.SLAVES
        }
        self._controlword = {s: ENABLE_WORD for s in SIDES}
        # each drive's last position (mm), the SYNC it answered, and the speed derived from it
        self._position: dict[str, tuple[float, int] | None] = {s: None for s in SIDES}
        self._speed = {s: 0.0 for s in SIDES}
        self._stall = {s: StallMonitor() for s in SIDES}  # a jammed drive (core.stall)
        self._pending_events: dict[str, int] = {s: 0 for s in SIDES}
        # strides whose profile went out; -1: not even the initial one (Table S1's 15/10/5,
        # sent on the first SYNC so that a listener has the profile from the first stride on)
        self._profiles_sent = {s: -1 for s in SIDES}
        self._last_profile_t = {s: -1e9 for s in SIDES}
        self._required = (
            plan.PDO_BY_NAME["DRIVE_FB_LEFT"].cob_id,
            plan.PDO_BY_NAME["DRIVE_FB_RIGHT"].cob_id,
            plan.PDO_BY_NAME["LOADCELL"].cob_id,
        )
        self._imu_cob = {plan.PDO_BY_NAME[f"IMU_{s.upper()}"].cob_id: s for s in SIDES}
        #: (COB-ID, side) of each drive's feedback TPDO: pairs, looped over three times a cycle
        self._fb_cob = tuple((plan.PDO_BY_NAME[f"DRIVE_FB_{s.upper()}"].cob_id, s) for s in SIDES)
        self._required_unpack = {
            cob: CODECS[plan.PDO_BY_COB[cob].name].unpack_raw for cob in self._required
        }
        self._force_scales = CODECS["LOADCELL"].scales
        self._cmd_cob = plan.PDO_BY_NAME["DRIVE_CMD"].cob_id
        self._next_heartbeat_check = 0  # no heartbeat can be overdue before this SYNC
        self._last_feedback: dict[str, DriveFeedback] | None = None
        self._stop_request: str | None = None  # a signal's: a trip at the next cycle
        self._imu_last: dict[str, bytes] = {}
        self._imu_repeats = {side: 0 for side in SIDES}
        self._force_last: tuple[int, ...] = ()  # the load cells' last raw readings
        self._force_repeats = [0, 0]  # per load-cell channel
        #: each PDO's length in the plan: a frame of another length is not decoded (CiA 301)
        self._length = {p.cob_id: p.length for p in plan.PDOS}
        # a DataFrame as every other 1 kHz frame: the receivers' attribute loads, specialised
        # for one class of message, then see one class only
        self._sync_msg = DataFrame(plan.SYNC_COB_ID, b"")

    # -- frames ---------------------------------------------------------------------------------
    def _send(self, cob_id: int, data: bytes) -> None:
        self.bus.send(DataFrame(cob_id, data))

    def _receive(self, msg: can.Message) -> None:
        if msg.is_error_frame or msg.is_remote_frame:
            return
        cob = msg.arbitration_id
        data = msg.data  # read only: every decoder unpacks from it
        length = self._length.get(cob)
        if length is not None and len(data) != length:
            self._wrong_length(cob, len(data))
            return
        self._last_seen[cob] = self.sync_count
        unpack = self._required_unpack.get(cob)  # a drive's or the load cells' TPDO
        if unpack is not None:
            self._feedback_fields[cob] = unpack(data)
        elif cob in self._imu_cob:
            self._on_imu(self._imu_cob[cob], data)
        elif 0x701 <= cob <= 0x77F:
            self._on_heartbeat(cob - 0x700, data)
        elif 0x081 <= cob <= 0x0FF:
            self._on_emcy(cob - 0x080, data)
        elif cob == plan.SYNC_COB_ID:  # the kernel's SYNC, back on the master's socket
            self._on_sync_frame(msg.timestamp)

    def _on_sync_frame(self, stamp: float) -> None:
        """A kernel-timed SYNC: its period from the kernel's receive time stamps."""
        if self._last_sync_stamp is not None:
            period = stamp - self._last_sync_stamp
            self.timing.periods_s.append(period)
            if period > MISSED_PERIOD_FACTOR * self.dt:
                self.timing.missed += 1
        self._last_sync_stamp = stamp
        self._syncs_pending += 1

    def _wrong_length(self, cob: int, length: int) -> None:
        """A PDO of another length than its mapping: not processed (CiA 301 has the consumer
        signal it, EMCY 0x8210 on a node), and the controller goes safe."""
        if self.fault_reason is None:
            p = plan.PDO_BY_COB[cob]
            reason = f"{p.producer}: {p.name} of {length} bytes, {p.length} mapped (corrupt PDO)"
            self.trip(reason, (plan.NODE_BY_NAME[p.producer].node_id,))

    def _check_load_cell(self, readings: tuple[int, ...]) -> None:
        """Each channel's raw reading against the last: a channel stuck at one value trips."""
        last, self._force_last = self._force_last, readings
        if not last:
            return  # the first reading: nothing to compare with
        repeats = self._force_repeats
        for channel in (0, 1):
            repeats[channel] = repeats[channel] + 1 if readings[channel] == last[channel] else 0
            if repeats[channel] >= FROZEN_FORCE_REPEATS and not self.tripped:
                n = repeats[channel] + 1
                self.trip(f"loadcell: channel {channel + 1} read the same {n} times (open or dead)")

    def _on_heartbeat(self, node_id: int, data: bytes) -> None:
        if node_id not in plan.NODE_BY_ID:
            return
        if data and data[0] == 0:
            self.trip(f"{_label(node_id)} rebooted (boot-up frame during operation)", (node_id,))
        elif data and data[0] != 5:
            self.trip(f"{_label(node_id)} left Operational (NMT state {data[0]})", (node_id,))
        self._heartbeat_seen[node_id] = self.sync_count  # later deadline: checking early is safe

    def _on_emcy(self, node_id: int, data: bytes) -> None:
        if len(data) < 8:
            self.trip(f"{_label(node_id)} sent a malformed EMCY ({len(data)} bytes)", (node_id,))
            return
        code, register = struct.unpack_from("<HB", data)
        if code & 0xFF00 == 0:
            return  # error reset / no error
        desc = EmcyError(code, register, data[3:], 0.0).get_desc()
        reason = f"{_label(node_id)} EMCY 0x{code:04X} ({desc}), error register 0x{register:02X}"
        self.trip(reason, (node_id,))

    # -- IMU ------------------------------------------------------------------------------------
    def _on_imu(self, side: str, data: bytes) -> None:
        frame = bytes(data)
        if frame == self._imu_last.get(side):
            self._imu_repeats[side] += 1
            if self._imu_repeats[side] >= FROZEN_IMU_REPEATS and self.fault_reason is None:
                repeats = self._imu_repeats[side] + 1
                self.trip(f"{plan.imu(side).name}: {repeats} identical frames in a row (frozen)")
        else:
            self._imu_repeats[side] = 0
            self._imu_last[side] = frame
        shank, shank_rate, foot, foot_rate = CODECS[f"IMU_{side.upper()}"].unpack(data)
        cal = self.zeroing.calibrations.get(side)
        if cal is None:
            self._calibrate(side, shank, foot)
            return
        kin = cal.kinematics(self.t, ImuReading(shank, shank_rate), ImuReading(foot, foot_rate))
        event = self.exo.on_imu(side, kin)
        if event is not None:
            foot_contact = event.kind is FOOT_CONTACT
            bit = plan.STATE_FOOT_CONTACT if foot_contact else plan.STATE_FOOT_OFF
            self._pending_events[side] |= bit

    def _calibrate(self, side: str, shank: float, foot: float) -> None:
        """Data File S2 line 2: the angles standing straight are the zero of both segments."""
        try:
            cal = self.zeroing.imu(side, shank, foot)
        except ValueError as exc:
            self.trip(f"{side} leg standing calibration: {exc}")
            return
        if cal is not None:
            self.log(
                f"{side} leg IMUs calibrated standing: shank {cal.shank.standing_raw:+.2f} deg, "
                f"foot {cal.foot.standing_raw:+.2f} deg"
            )

    # -- the cycle ------------------------------------------------------------------------------
    def run(
        self, should_stop: Callable[[ControllerMaster], bool], max_seconds: float = 3600.0
    ) -> None:
        """Send SYNCs until ``should_stop`` says so, the run ends (DONE) or it faults."""
        start = time.perf_counter()
        previous = None
        after_trip = safe_for = 0
        if self.realtime:
            self._gc.begin()
        if self.kernel_sync:
            self._start_kernel_sync()
        try:
            while self.t < max_seconds:
                if self._stop_request is not None and self.fault_reason is None:
                    self.trip(self._stop_request)
                if self.kernel_sync:
                    self.sync_count += self._wait_kernel_sync()  # SYNCs passed meanwhile
                elif self.realtime:
                    previous = self._wait_wall_clock(start, previous)
                self.sync_count += 1  # frames from here on answer this SYNC
                self.t = self.sync_count * self.dt
                if not self.kernel_sync:
                    self.bus.send(self._sync_msg)
                self._cycle()
                if self.fault_reason is not None or self.exo.done:
                    after_trip += 1
                    # a normal end trusts the load cells to confirm the slack cable; after a
                    # fault no sensor is trusted (an open load cell reads a slack cable): the
                    # safe state is kept for SAFE_STATE_MAX_S
                    confirmed = not self.tripped and self._safe_confirmed()
                    safe_for = safe_for + 1 if confirmed else 0
                    if safe_for >= SAFE_STATE_SYNCS or after_trip * self.dt >= SAFE_STATE_MAX_S:
                        break
                elif should_stop(self):
                    self.exo.request_shutdown()
        finally:
            self._stop_kernel_sync()
            if self.realtime:
                self._gc.end()
                self.timing.gc_collections = self._gc.collections
                self.timing.gc_longest_s = self._gc.longest_s
        self.loop_wall_s = time.perf_counter() - start

    def _cycle(self) -> None:
        if not self.realtime:
            self._collect()
            self._supervise()
            self._control()
            return
        self._collect()
        fed = time.perf_counter()
        self._supervise()
        self._control()
        self.timing.cycle(self.sync_count, self._sync_seen_at, fed, time.perf_counter())

    def _start_kernel_sync(self) -> None:
        """The broadcast manager sends the SYNC from here on, on the kernel's timer."""
        self._sync_task = self.bus.send_periodic(self._sync_msg, self.dt, store_task=False)

    def _stop_kernel_sync(self) -> None:
        task, self._sync_task = self._sync_task, None
        if task is not None:
            task.stop()

    def _wait_kernel_sync(self) -> int:
        """Read the bus until the next kernel SYNC; returns how many more came meanwhile (the
        cycles this master missed: the bus's count is kept, the nodes counted them too)."""
        self._gc.collect_if_due(slack=not self._syncs_pending)  # in the wait, not a cycle
        deadline = time.perf_counter() + KERNEL_SYNC_TIMEOUT_S
        while not self._syncs_pending:
            remaining = deadline - time.perf_counter()
            if remaining <= 0.0:
                # the safe state still needs SYNCs (the command RPDO is synchronous): the
                # master sends its own from here on
                self._stop_kernel_sync()
                self.kernel_sync = False
                wait_ms = KERNEL_SYNC_TIMEOUT_S * 1e3
                self.trip(f"no SYNC from the kernel's timer for {wait_ms:.0f} ms")
                return 0
            msg = self.bus.recv(remaining)
            if msg is not None:
                self._receive(msg)
        self._sync_seen_at = time.perf_counter()
        passed, self._syncs_pending = self._syncs_pending - 1, 0
        return passed

    def _wait_wall_clock(self, start: float, previous: float | None) -> float:
        """Wait for the next SYNC time reading the bus: frames are taken as they come and the
        CPU is left to the other processes (a spin would starve the HIL on a small machine)."""
        target = start + (self.sync_count + 1) * self.dt
        self._gc.collect_if_due(slack=target > time.perf_counter())  # in the wait
        while (remaining := target - time.perf_counter()) > 0.0:
            msg = self.bus.recv(remaining)
            if msg is not None:
                self._receive(msg)
        now = self._sync_seen_at = time.perf_counter()
        if previous is not None:
            self.timing.periods_s.append(now - previous)
            if now - previous > MISSED_PERIOD_FACTOR * self.dt:
                self.timing.missed += 1
        return now

    def _collect(self) -> None:
        """Take this cycle's frames: in lock-step wait for this SYNC's 1 kHz TPDOs; in real
        time wait for them a bounded time, then go on with the latest of each."""
        if self.realtime:
            self._collect_realtime()
            return
        raw = self._feedback_fields  # holds the required TPDOs only
        raw.clear()
        recv, receive, required = self.bus.recv, self._receive, len(self._required)
        if self.fault_reason is not None:
            required = 0  # the safe-state SYNCs only carry the stop: no waiting on a lost node
        if self._in_memory is not None:
            # every answer to this SYNC is queued already, and one not queued will not come:
            # take them straight from the queue (frames a handler's sends bring in, too)
            queue = self._in_memory
            while queue:
                receive(queue.popleft())
            if len(raw) < required:
                self._feedback_missing(NOT_COMING)
            return
        # on a bus that delivers at once (the in-memory one behind a proxy) a missing frame
        # will not come either
        wait_s = 0.0 if getattr(self.bus, "delivers_at_once", False) else LOCKSTEP_DEADLINE_S
        deadline = time.monotonic() + wait_s
        while len(raw) < required:
            msg = recv(max(deadline - time.monotonic(), 0.0))  # at once when one is queued
            if msg is None:
                waited = f"within {wait_s:.1f} s" if wait_s else NOT_COMING
                self._feedback_missing(waited)
                return
            receive(msg)
        while (msg := recv(0.0)) is not None:
            receive(msg)

    def _feedback_missing(self, waited: str) -> None:
        """This SYNC's TPDOs did not all come: the controller goes safe, naming them."""
        raw = self._feedback_fields
        missing = [c for c in self._required if c not in raw]
        names = ", ".join(
            f"{plan.PDO_BY_COB[c].name} from {plan.PDO_BY_COB[c].producer}" for c in missing
        )
        producers = tuple(plan.NODE_BY_NAME[plan.PDO_BY_COB[c].producer].node_id for c in missing)
        self.trip(f"no {names} for SYNC {self.sync_count} {waited}", producers)

    def _collect_realtime(self) -> None:
        """Up to REALTIME_FEEDBACK_WAIT_S for this SYNC's TPDOs, then what is queued. With the
        kernel's SYNC, reading stops at the next SYNC: the frames after it answer that one."""
        deadline = time.perf_counter() + REALTIME_FEEDBACK_WAIT_S
        while not self._feedback_fresh() and not self._syncs_pending:
            remaining = deadline - time.perf_counter()
            if remaining <= 0.0:
                break
            msg = self.bus.recv(remaining)
            if msg is not None:
                self._receive(msg)
        if not self._feedback_fresh():
            self.timing.stale_feedback += 1
        while not self._syncs_pending and (msg := self.bus.recv(0.0)) is not None:
            self._receive(msg)

    def _safe_confirmed(self) -> bool:
        """This SYNC's feedback shows every drive with its motor unpowered and both cables
        slack on the load cells."""
        feedback = self._last_feedback
        if feedback is None or any(f.force_n >= SLACK_FORCE_N for f in feedback.values()):
            return False
        for cob, _ in self._fb_cob:
            fields = self._feedback_fields.get(cob)
            if fields is None or self._last_seen.get(cob) != self.sync_count:
                return False
            if cia402.decode_statusword(fields[1]) not in UNPOWERED:
                return False
        return True

    def _feedback_fresh(self) -> bool:
        return all(self._last_seen.get(cob) == self.sync_count for cob in self._required)

    def _supervise(self) -> None:
        if self.fault_reason is not None:
            return
        if self.sync_count >= self._next_heartbeat_check and self._heartbeats_lost():
            return
        if self.realtime:
            for cob in self._required:
                age = self.sync_count - self._last_seen.get(cob, 0)
                if self.sync_count > REALTIME_MISSED_CYCLES and age > REALTIME_MISSED_CYCLES:
                    p = plan.PDO_BY_COB[cob]
                    producer = plan.NODE_BY_NAME[p.producer].node_id
                    self.trip(f"{p.producer}: {p.name} missing for {age} SYNC periods", (producer,))
                    return
        for cob, side in self._fb_cob:
            fields = self._feedback_fields.get(cob)
            if fields is None:
                continue
            status = fields[1]
            state = cia402.decode_statusword(status)
            if state is not OPERATION_ENABLED and self._controlword[side] == ENABLE_WORD:
                drive = plan.drive(side)
                reason = f"{drive.name}: drive in {state.value} (statusword 0x{status:04X})"
                self.trip(reason, (drive.node_id,))
                return

    def _heartbeats_lost(self) -> bool:
        """Trip on a node silent beyond the timeout; else set when the next one can be due."""
        deadlines = []
        for n in plan.SLAVES:
            seen = self._heartbeat_seen.setdefault(n.node_id, self.sync_count)
            silent = self.sync_count - seen
            if silent > self._heartbeat_timeout[n.node_id]:
                lost_ms = 1000 * silent * self.dt
                self.trip(f"{_label(n.node_id)} heartbeat lost for {lost_ms:.0f} ms", (n.node_id,))
                return True
            deadlines.append(seen + self._heartbeat_timeout[n.node_id])
        # a heartbeat received meanwhile only moves a deadline later: checking early is safe
        self._next_heartbeat_check = min(deadlines) + 1
        return False

    def _feedback(self) -> dict[str, DriveFeedback]:
        load_cells = self._required[2]
        raw_force = self._feedback_fields.get(load_cells, (0, 0))
        if self._last_seen.get(load_cells) == self.sync_count:
            self._check_load_cell(raw_force)
        scale_l, scale_r = self._force_scales
        force_l, force_r = raw_force[0] * scale_l, raw_force[1] * scale_r
        tared = self.zeroing.tared
        forces = self.zeroing.forces({"left": force_l, "right": force_r})
        if self.zeroing.tared and not tared:
            tare = self.zeroing.tare
            self.log(f"load cells zeroed: left {tare['left']:+.2f} N, right {tare['right']:+.2f} N")
        out = {}
        mm = self.scaling.mm
        for cob, side in self._fb_cob:
            fields = self._feedback_fields.get(cob)
            last = self._position[side]
            if fields is None:
                x = last[0] if last is not None else 0.0
            else:
                x = mm(fields[0])
                seen = self._last_seen.get(cob, self.sync_count)
                if last is not None and seen > last[1]:
                    # the speed over the SYNCs between two samples: a stale cycle in real
                    # time reuses the last speed rather than reading a stop
                    self._speed[side] = (x - last[0]) / ((seen - last[1]) * self.dt)
                self._position[side] = (x, seen)
            out[side] = DriveFeedback(x, self._speed[side], forces[side])
        return out

    def _control(self) -> None:
        feedback = self._last_feedback = self._feedback()
        if self.zeroing.calibrated or self.fault_reason is not None:
            commands = self.exo.step(self.t, feedback)
        else:  # standing calibration first: hold the cables where they are
            commands = {s: HOLD_BEFORE_CALIBRATION for s in SIDES}
        self._send_commands(commands)
        self._check_stalls(feedback, commands)
        self._report(feedback, commands)
        # by the SYNCs since the last one, not the count's multiples: a kernel-timed SYNC
        # can pass a cycle by (its count jumps), and the drives' consumers must not starve
        if self.sync_count - self._heartbeat_sent_at >= CONTROLLER_HEARTBEAT_SYNCS:
            self._heartbeat_sent_at = self.sync_count
            self._send(0x700 + plan.CONTROLLER.node_id, b"\x05")

    def _check_stalls(
        self, feedback: dict[str, DriveFeedback], commands: dict[str, LegCommand]
    ) -> None:
        """Each drive's position against its command, on fresh feedback only (a stale cycle
        in real time repeats the last position: that is no jam)."""
        for cob, side in self._fb_cob:
            if self._last_seen.get(cob) != self.sync_count or self.fault_reason is not None:
                continue
            c = commands[side]
            if self._stall[side].step(feedback[side].retraction_mm, c.velocity_mm_s * c.enable):
                periods = self._stall[side].still_periods
                drive = plan.drive(side)
                self.trip(
                    f"{drive.name}: jammed, no motion in {periods} commanded ms", (drive.node_id,)
                )

    def _report(self, feedback: dict[str, DriveFeedback], commands: dict[str, LegCommand]) -> None:
        """The cycle's record and the controller's own frames: telemetry, profile updates."""
        self.trace.record(self.t, self.exo, feedback, commands)
        if self.sync_count % plan.TELEMETRY_SYNC_DIVIDER == 0:
            self._send_telemetry(commands)
        self._send_profiles()

    def _send_commands(self, commands: dict[str, LegCommand]) -> None:
        counts = self.scaling.counts
        left, right = commands["left"], commands["right"]
        self._send(
            self._cmd_cob,
            CODECS["DRIVE_CMD"].pack_raw(
                counts(left.velocity_mm_s) if left.enable else 0,
                counts(right.velocity_mm_s) if right.enable else 0,
            ),
        )
        for side in SIDES:
            word = ENABLE_WORD if commands[side].enable else DISABLE_WORD
            if word != self._controlword[side]:
                self._controlword[side] = word
                name = f"DRIVE_CTRL_{side.upper()}"
                self._send(plan.PDO_BY_NAME[name].cob_id, CODECS[name].pack_raw(word))

    def _send_telemetry(self, commands: dict[str, LegCommand]) -> None:
        for side in SIDES:
            c = commands[side]
            stance = plan.STATE_STANCE if c.in_stance else 0
            state = MODE_CODES[c.mode] | stance | self._pending_events[side]
            self._pending_events[side] = 0
            strides = len(self.exo.legs[side].tracker.strides) & 0xFF
            name = f"TELEMETRY_{side.upper()}"
            data = CODECS[name].pack(c.f_des, c.v_fb, c.v_ff, state, strides)
            self._send(plan.PDO_BY_NAME[name].cob_id, data)

    def _send_profiles(self) -> None:
        for side in SIDES:
            tracker = self.exo.legs[side].tracker
            strides = tracker.strides
            if len(strides) == self._profiles_sent[side]:
                continue
            if self.t - self._last_profile_t[side] < plan.PROFILE_MIN_INTERVAL_MS / 1000.0:
                continue  # inhibit time
            self._profiles_sent[side] = len(strides)
            self._last_profile_t[side] = self.t
            if strides:
                est = strides[-1].estimate
                p, accepted = est.updated, est.accepted
            else:
                p, accepted = tracker.estimated, True  # the initial profile
            name = f"PROFILE_{side.upper()}"
            self._send(
                plan.PDO_BY_NAME[name].cob_id,
                CODECS[name].pack(
                    p.mu, p.sigma1, p.sigma2, 1 if accepted else 0, len(strides) & 0xFF
                ),
            )

    # -- safe state -----------------------------------------------------------------------------
    def emergency_stop(self) -> None:
        """When the loop itself has failed (an exception): zero velocity and Disable voltage to
        both drives at once, with a SYNC so that the synchronous command applies; nothing
        here may depend on the state that failed."""
        self._send(self._cmd_cob, CODECS["DRIVE_CMD"].pack_raw(0, 0))
        for side in SIDES:
            name = f"DRIVE_CTRL_{side.upper()}"
            self._send(plan.PDO_BY_NAME[name].cob_id, CODECS[name].pack_raw(DISABLE_WORD))
            self._controlword[side] = DISABLE_WORD
        self.bus.send(self._sync_msg)

    def request_stop(self, reason: str) -> None:
        """Safe to call from a signal handler: the next cycle trips with ``reason``, the
        safe-state SYNCs run, and the run ends as after any trip (its log then written)."""
        self._stop_request = reason

    @property
    def tripped(self) -> bool:
        """A fault stopped the run: the bus's (``fault_reason``) or a leg's own (a limit)."""
        return self.fault_reason is not None or self.exo.fault is not None

    def trip(self, reason: str, culprits: tuple[int, ...] = ()) -> None:
        """Both legs to the safe state; the first reason is kept. ``culprits``: the node IDs
        at fault; a drive among them is disabled at once (it cannot be trusted to release its
        cable), the others pay theirs out first (``LegController.trip``)."""
        if self.fault_reason is None:
            self.fault_reason = reason
            self.log(f"FAULT at t = {self.t:.3f} s: {reason}")
        frozen = tuple(side for side in SIDES if plan.drive(side).node_id in culprits)
        self.exo.trip(reason, self.t, source="bus", frozen=frozen)


def _label(node_id: int) -> str:
    n = plan.NODE_BY_ID.get(node_id)
    return f"{n.name} (node {node_id})" if n else f"node {node_id}"

"""Network boot by the controller: NMT, identity, PDO and heartbeat set-up, CiA 402 power-up.

Every step has a bounded wait and fails with a ``BootError`` that names the node and what was
wrong, so that an operator at the bench knows which cable to check. The order:

1. NMT *reset node* to all, then the boot-up frame of every node of the plan;
2. identity (0x1018): vendor, product code and major revision of every node against the plan;
3. PDOs by SDO (CiA 301: invalidate, clear the mapping, write entries, set the count, validate),
   every PDO not in the plan invalidated, so nothing unplanned reaches the bus;
4. heartbeat: producer time (0x1017) on every node, and on the drives a consumer of the
   controller's heartbeat (0x1016), so a drive faults by itself if the controller dies;
5. CiA 402 on each drive, by SDO: on a lost connection disable voltage (0x6007 = 2), on a
   fault disable the drive at once (0x605E = 0), profile velocity mode (0x6060 = 3), zero
   target, ramps, then Shutdown, Switch on, Enable operation, each checked on the statusword;
6. NMT start. The SYNC is the caller's: it also carries time in lock-step.

No thread reads the bus for it: every wait reads the bus in the caller's thread
(``firmware_py.master.polling``).
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable
from dataclasses import dataclass

import canopen
from canopen.objectdictionary import ObjectDictionary
from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError

from firmware_py.canbus import cia402, plan
from firmware_py.canbus.cia402 import Command, State
from firmware_py.master.polling import BusPump, PolledRemoteNode

BOOTUP_TIMEOUT_S = 5.0
STATE_TIMEOUT_S = 1.0
STATE_POLL_S = 0.002  # between two reads of a drive's statusword
PROFILE_ACCELERATION = 2_000_000_000  # counts/s^2 (~930 m/s^2): the velocity loop, not a ramp
QUICK_STOP_DECELERATION = 20_000_000
MASTER_NMT_STATE = 0x05  # the controller's heartbeat shows Operational
ABORT_CONNECTION_DISABLE_VOLTAGE = 2  # CiA 402 0x6007
FAULT_REACTION_DISABLE_DRIVE = 0  # CiA 402 0x605E


#: (index, struct format, value) of every drive's CiA 402 configuration, in write order
DRIVE_CONFIGURATION: tuple[tuple[int, str, int], ...] = (
    # a drive that loses the controller (its heartbeat, or its own bus-off) frees its motor at
    # once: for a cable, the slack state (Elmo's default, 1, goes through the fault
    # reaction's deceleration, still pulling)
    (0x6007, "<h", ABORT_CONNECTION_DISABLE_VOLTAGE),
    # and a drive that faults frees it at once too, rather than stopping the motor on a ramp
    # first (Elmo's default, 2: the quick-stop ramp, pulling all the while)
    (0x605E, "<h", FAULT_REACTION_DISABLE_DRIVE),
    (0x6060, "<b", cia402.PROFILE_VELOCITY_MODE),
    (0x60FF, "<i", 0),
    (0x6083, "<I", PROFILE_ACCELERATION),
    (0x6084, "<I", PROFILE_ACCELERATION),
    (0x6085, "<I", QUICK_STOP_DECELERATION),
)


class BootError(RuntimeError):
    """The network could not be brought up; the message names the node."""


@dataclass(frozen=True)
class NodeReport:
    name: str
    node_id: int
    vendor_id: int
    product_code: int
    revision: int
    serial: int


def _label(node: plan.Node) -> str:
    return f"{node.name} (node {node.node_id})"


class NetworkBoot:
    """Runs the boot sequence over a ``canopen.Network``, reading its bus in this thread."""

    def __init__(
        self,
        network: canopen.Network,
        nodes: tuple[plan.Node, ...] = plan.SLAVES,
        log: Callable[[str], None] = lambda _: None,
        realtime: bool = False,
    ) -> None:
        self.network = network
        self.nodes = nodes
        self.log = log
        heartbeat_s = plan.heartbeat_ms(plan.CONTROLLER) / 1000.0 if realtime else None
        self.pump = BusPump(network, self.send_heartbeat, heartbeat_s)
        self.remote: dict[str, canopen.RemoteNode] = {}
        for n in nodes:
            remote = PolledRemoteNode(n.node_id, ObjectDictionary(), self.pump)
            remote.sdo.RESPONSE_TIMEOUT = 0.5
            remote.sdo.MAX_RETRIES = 2
            network.add_node(remote)
            self.remote[n.name] = remote
        self._bootups: set[int] = set()
        for n in nodes:
            network.subscribe(0x700 + n.node_id, self._on_heartbeat)

    def _on_heartbeat(self, can_id: int, data: bytes, timestamp: float) -> None:
        if data and data[0] == 0:
            self._bootups.add(can_id - 0x700)

    def send_heartbeat(self) -> None:
        """The master's own heartbeat (CiA 301: the drives' consumers arm on the first one)."""
        self.network.send_message(0x700 + plan.CONTROLLER.node_id, bytes([MASTER_NMT_STATE]))

    def run(self) -> list[NodeReport]:
        self.send_heartbeat()  # from the start of boot
        self.reset_and_wait()
        reports = [self.check_identity(n) for n in self.nodes]
        for n in self.nodes:
            self.configure_node(n)
        self.send_heartbeat()  # the consumers just configured arm on it
        drives = [n for n in self.nodes if n.kind == "drive"]
        try:
            for n in drives:
                self.power_up_drive(n)
        except BootError:
            self.disable_drives(drives)  # one drive failed: none is left enabled
            raise
        self.network.nmt.state = "OPERATIONAL"
        self.log("NMT start: all nodes operational")
        return reports

    def configure_node(self, n: plan.Node) -> None:
        """PDOs and heartbeat, written and read back (the drives' CiA 402 objects come with
        their power-up, ``configure_drive``)."""
        self.configure_pdos(n)
        self.configure_heartbeat(n)

    def disable_drives(self, drives: list[plan.Node]) -> None:
        """After a failed boot: every drive to Switch on disabled (Disable voltage), its motor
        unpowered and the cable free, whichever state the sequence left it in; a drive that
        does not answer is named in the log (its own heartbeat consumer is its last guard)."""
        for n in drives:
            try:
                self.remote[n.name].sdo.download(
                    0x6040, 0, struct.pack("<H", int(Command.DISABLE_VOLTAGE))
                )
                self.log(f"{_label(n)}: disabled after the failed boot")
            except (SdoAbortedError, SdoCommunicationError) as exc:
                self.log(f"{_label(n)}: could not be disabled after the failed boot: {exc}")

    # -- 1. NMT -------------------------------------------------------------------------------
    def reset_and_wait(self, timeout: float = BOOTUP_TIMEOUT_S) -> None:
        self._bootups.clear()
        self.network.nmt.state = "RESET"
        expected = {n.node_id for n in self.nodes}
        if not self.pump.until(lambda: expected <= self._bootups, timeout):
            missing = [_label(n) for n in self.nodes if n.node_id not in self._bootups]
            raise BootError(f"no boot-up within {timeout:.1f} s from {', '.join(missing)}")
        self.log(f"boot-up from {len(expected)} nodes")

    # -- 2. identity --------------------------------------------------------------------------
    def check_identity(self, n: plan.Node) -> NodeReport:
        values = [self._u32(n, 0x1018, s) for s in (1, 2, 3, 4)]
        vendor, product, revision, serial = values
        if (vendor, product) != (n.vendor_id, n.product_code):
            raise BootError(
                f"{_label(n)} is vendor 0x{vendor:08X} product 0x{product:08X}; the plan "
                f"expects vendor 0x{n.vendor_id:08X} product 0x{n.product_code:08X}"
            )
        # CiA 301 0x1018:3: the upper 16 bits are the major revision (the CANopen behaviour:
        # objects, PDOs), the lower the minor (fixes without a change of behaviour)
        if revision >> 16 != n.revision >> 16:
            raise BootError(
                f"{_label(n)} is revision 0x{revision:08X}; the plan expects major revision "
                f"0x{n.revision >> 16:04X} (0x{n.revision:08X}): its CANopen behaviour may differ"
            )
        minor = "" if revision == n.revision else f" (the plan's 0x{n.revision:08X}: minor only)"
        self.log(
            f"{_label(n)}: vendor 0x{vendor:X} product 0x{product:X} revision 0x{revision:X}"
            f"{minor} serial {serial}"
        )
        return NodeReport(n.name, n.node_id, vendor, product, revision, serial)

    # -- 3. PDOs ------------------------------------------------------------------------------
    def configure_pdos(self, n: plan.Node) -> None:
        used_r = {p.pdo_number[n.name]: p for p in plan.rpdos_of(n.name)}
        used_t = {p.pdo_number[n.name]: p for p in plan.tpdos_of(n.name)}
        for comm, mapping, used in ((0x1400, 0x1600, used_r), (0x1800, 0x1A00, used_t)):
            for number in range(1, 513):
                index = comm + number - 1
                cob = self._probe_u32(n, index, 1)
                if cob is None:
                    break  # no such PDO on this device
                pdo = used.get(number)
                self._download(n, index, 1, struct.pack("<I", (cob | 0x80000000)))
                if pdo is None:
                    continue
                self._download(n, index, 2, bytes([pdo.transmission_type]))
                if comm == 0x1800 and pdo.inhibit_ms:
                    self._download(n, index, 3, struct.pack("<H", round(pdo.inhibit_ms * 10)))
                entries = pdo.mapping_for(n.name)
                self._download(n, mapping + number - 1, 0, b"\0")
                for sub, (obj, objsub, bits) in enumerate(entries, start=1):
                    raw = (obj << 16) | (objsub << 8) | bits
                    self._download(n, mapping + number - 1, sub, struct.pack("<I", raw))
                self._download(n, mapping + number - 1, 0, bytes([len(entries)]))
                self._download(n, index, 1, struct.pack("<I", pdo.cob_id))
                self._verify(n, mapping + number - 1, 0, len(entries))
                self._verify(n, index, 1, pdo.cob_id)
        self.log(f"{_label(n)}: {len(used_r)} RPDO, {len(used_t)} TPDO configured and read back")

    # -- 4. heartbeat -------------------------------------------------------------------------
    def configure_heartbeat(self, n: plan.Node) -> None:
        self._download(n, 0x1017, 0, struct.pack("<H", plan.heartbeat_ms(n)))
        if n.kind == "drive":
            consumer = (plan.CONTROLLER.node_id << 16) | plan.heartbeat_consumer_ms(plan.CONTROLLER)
            self._download(n, 0x1016, 1, struct.pack("<I", consumer))

    # -- 5. CiA 402 ---------------------------------------------------------------------------
    def power_up_drive(self, n: plan.Node) -> None:
        self.configure_drive(n)
        self.enable_drive(n)

    def configure_drive(self, n: plan.Node) -> None:
        """The CiA 402 objects the controller relies on, written and read back; the drive is
        left in whatever state it is (``enable_drive`` powers it)."""
        for index, fmt, value in DRIVE_CONFIGURATION:
            self._download(n, index, 0, struct.pack(fmt, value))
            read = struct.unpack(fmt, self._upload(n, index, 0)[: struct.calcsize(fmt)])[0]
            if read != value:
                raise BootError(f"{_label(n)}: 0x{index:04X} written {value}, read back {read}")

    def enable_drive(self, n: plan.Node) -> None:
        """Fault reset where needed, then Shutdown, Switch on, Enable operation, each checked
        on the statusword, and the mode display checked."""
        if self.drive_state(n) is State.FAULT:
            self._controlword(n, Command.FAULT_RESET)
            self._wait_state(n, State.SWITCH_ON_DISABLED)
            self._controlword(n, 0)
        for command, target in (
            (Command.SHUTDOWN, State.READY_TO_SWITCH_ON),
            (Command.SWITCH_ON, State.SWITCHED_ON),
            (Command.ENABLE_OPERATION, State.OPERATION_ENABLED),
        ):
            self._controlword(n, command)
            self._wait_state(n, target)
        mode = struct.unpack("<b", self._upload(n, 0x6061, 0)[:1])[0]
        if mode != cia402.PROFILE_VELOCITY_MODE:
            raise BootError(f"{_label(n)} shows mode {mode}, not profile velocity (3)")
        self.log(f"{_label(n)}: Operation enabled, profile velocity mode")

    def drive_state(self, n: plan.Node) -> State:
        word = struct.unpack("<H", self._upload(n, 0x6041, 0)[:2])[0]
        return cia402.decode_statusword(word)

    def _controlword(self, n: plan.Node, word: int) -> None:
        self._download(n, 0x6040, 0, struct.pack("<H", int(word)))

    def _wait_state(self, n: plan.Node, target: State, timeout: float = STATE_TIMEOUT_S) -> None:
        deadline = time.monotonic() + timeout
        while True:
            state = self.drive_state(n)
            if state is target:
                return
            if state is State.FAULT and target is not State.FAULT:
                code = struct.unpack("<H", self._upload(n, 0x603F, 0)[:2])[0]
                raise BootError(
                    f"{_label(n)} faulted (error code 0x{code:04X}) on the way to {target.value}"
                )
            if time.monotonic() > deadline:
                raise BootError(
                    f"{_label(n)} stayed in {state.value}, expected "
                    f"{target.value} within {timeout:.1f} s"
                )
            self.pump.once(STATE_POLL_S)  # whatever else came in, or a short wait

    # -- SDO helpers --------------------------------------------------------------------------
    def _upload(self, n: plan.Node, index: int, sub: int) -> bytes:
        try:
            return self.remote[n.name].sdo.upload(index, sub)
        except SdoCommunicationError as exc:
            raise BootError(f"{_label(n)} did not answer SDO 0x{index:04X}:{sub}: {exc}") from None
        except SdoAbortedError as exc:
            raise BootError(f"{_label(n)} aborted SDO read 0x{index:04X}:{sub}: {exc}") from None

    def _download(self, n: plan.Node, index: int, sub: int, data: bytes) -> None:
        try:
            self.remote[n.name].sdo.download(index, sub, data)
        except SdoCommunicationError as exc:
            raise BootError(f"{_label(n)} did not answer SDO 0x{index:04X}:{sub}: {exc}") from None
        except SdoAbortedError as exc:
            raise BootError(f"{_label(n)} refused SDO write 0x{index:04X}:{sub}: {exc}") from None

    def _verify(self, n: plan.Node, index: int, sub: int, written: int) -> None:
        """Read back what a write set: a node that accepted it but holds another value (a
        write it silently clipped or ignored) stops the boot with both values."""
        read = self._u32(n, index, sub)
        if read != written:
            raise BootError(
                f"{_label(n)}: 0x{index:04X}:{sub} written 0x{written:X}, read back 0x{read:X}"
            )

    def _probe_u32(self, n: plan.Node, index: int, sub: int) -> int | None:
        """The value, or None when the object does not exist (abort 0x06020000)."""
        try:
            raw = self.remote[n.name].sdo.upload(index, sub)
        except SdoAbortedError as exc:
            if exc.code == 0x06020000:
                return None
            raise BootError(f"{_label(n)} aborted SDO read 0x{index:04X}:{sub}: {exc}") from None
        except SdoCommunicationError as exc:
            raise BootError(f"{_label(n)} did not answer SDO 0x{index:04X}:{sub}: {exc}") from None
        return int.from_bytes(raw[:4].ljust(4, b"\0"), "little")

    def _u32(self, n: plan.Node, index: int, sub: int) -> int:
        return int.from_bytes(self._upload(n, index, sub)[:4].ljust(4, b"\0"), "little")

"""Network boot by the controller: NMT, identity, PDO and heartbeat set-up, CiA 402 power-up.

Every step has a bounded wait and fails with a ``BootError`` that names the node and what was
wrong, so that an operator at the bench knows which cable to check. The order:

1. NMT *reset node* to all, then the boot-up frame of every node of the plan;
2. identity (0x1018): vendor, product code and major revision of every node against its DCF
   (and the serial number where the file pins one);
3. the configuration of each node from its DCF (``firmware_py.master.configuration``):
   canopen's ``load_configuration`` writes the PDOs (CiA 301: invalidate, clear the mapping,
   write entries, set the count, validate; every PDO not in the plan left invalid), the
   heartbeat producer (0x1017) and, on the drives, the consumer of the controller's heartbeat
   (0x1016) and the CiA 402 objects of the safe state (a lost controller: quick stop with the
   drive function disabled, the motor free; a fault: the drive disabled at once), the mode,
   ramps and velocity limit; then every value written is read back;
4. CiA 402 power-up of each drive: Shutdown, Switch on, Enable operation, each checked on the
   statusword, and the mode display;
5. NMT start. The SYNC is the caller's: it also carries time in lock-step.

No thread reads the bus for it: every wait reads the bus in the caller's thread
(``firmware_py.master.polling``).
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import canopen
from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError

from firmware_py.canbus import cia402, plan
from firmware_py.canbus.cia402 import Command, State
from firmware_py.master import configuration
from firmware_py.master.polling import BusPump, PolledRemoteNode

BOOTUP_TIMEOUT_S = 5.0
STATE_TIMEOUT_S = 1.0
STATE_POLL_S = 0.002  # between two reads of a drive's statusword
MASTER_NMT_STATE = 0x05  # the controller's heartbeat shows Operational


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
        nodes: tuple[plan.Node, ...] | None = None,
        log: Callable[[str], None] = lambda _: None,
        realtime: bool = False,
        dcf_files: Mapping[str, str | Path] | None = None,
    ) -> None:
        """``dcf_files``: node name -> its DCF, where not the project's own. Every file is
        read and held to the bus plan here, before anything goes on the bus: a
        ``ConfigurationError`` names the file and what differs."""
        self.network = network
        self.nodes = nodes = plan.SLAVES if nodes is None else nodes
        self.log = log
        self.dcf_files = dict(dcf_files or {})
        self.dcf = {n.name: configuration.load_dcf(n, self.dcf_files.get(n.name)) for n in nodes}
        for n in nodes:
            if problems := configuration.plan_mismatches(self.dcf[n.name], n):
                raise configuration.ConfigurationError(
                    f"{n.name}: {self.dcf_file(n)} differs from the bus plan: "
                    + "; ".join(problems)
                )
        heartbeat_s = plan.heartbeat_ms(plan.CONTROLLER) / 1000.0 if realtime else None
        self.pump = BusPump(network, self.send_heartbeat, heartbeat_s)
        self.remote: dict[str, canopen.RemoteNode] = {}
        for n in nodes:
            remote = PolledRemoteNode(n.node_id, self.dcf[n.name], self.pump)
            remote.sdo.RESPONSE_TIMEOUT = 0.5
            remote.sdo.MAX_RETRIES = 2
            network.add_node(remote)
            self.remote[n.name] = remote
        self._bootups: set[int] = set()
        for n in nodes:
            network.subscribe(0x700 + n.node_id, self._on_heartbeat)

    def dcf_file(self, n: plan.Node) -> str:
        return configuration.dcf_path(n, self.dcf_files.get(n.name)).name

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
                self.enable_drive(n)
        except BootError:
            self.disable_drives(drives)  # one drive failed: none is left enabled
            raise
        self.network.nmt.state = "OPERATIONAL"
        self.log("NMT start: all nodes operational")
        return reports

    def configure_node(self, n: plan.Node) -> None:
        """The node's DCF downloaded (canopen's ``load_configuration``), then every value it
        wrote read back: a refused write, or one that reads back otherwise, stops the boot
        with the object and both values."""
        od = self.dcf[n.name]
        try:
            writes = configuration.download(self.remote[n.name])
        except configuration.DownloadFailed as failed:
            w, cause = failed.write, failed.cause
            what = (
                f"0x{w.index:04X}:{w.subindex} = "
                f"{configuration.describe(od, w.index, w.subindex, w.data)}"
                if w is not None
                else "the first write"
            )
            verb = "did not answer" if isinstance(cause, SdoCommunicationError) else "refused"
            raise BootError(f"{_label(n)} {verb} {what} of its DCF: {cause}") from None
        final = configuration.final_values(writes)
        for (index, sub), written in final.items():
            read = self._upload(n, index, sub)[: len(written)]
            if read != written:
                shown = configuration.describe(od, index, sub, written)
                got = configuration.describe(od, index, sub, read)
                raise BootError(
                    f"{_label(n)}: 0x{index:04X}:{sub} written {shown}, read back {got}"
                )
        self.log(f"{_label(n)}: {len(final)} objects of its DCF written and read back")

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
        want = configuration.identity(self.dcf[n.name])
        if (vendor, product) != (want.vendor_id, want.product_code):
            raise BootError(
                f"{_label(n)} is vendor 0x{vendor:08X} product 0x{product:08X}; its DCF "
                f"expects vendor 0x{want.vendor_id:08X} product 0x{want.product_code:08X}"
            )
        # CiA 301 0x1018:3: the upper 16 bits are the major revision (the CANopen behaviour:
        # objects, PDOs), the lower the minor (fixes without a change of behaviour)
        if revision >> 16 != want.revision >> 16:
            raise BootError(
                f"{_label(n)} is revision 0x{revision:08X}; its DCF expects major revision "
                f"0x{want.revision >> 16:04X} (0x{want.revision:08X}): its CANopen behaviour "
                "may differ"
            )
        if want.serial is not None and serial != want.serial:
            raise BootError(f"{_label(n)} is serial {serial}; its DCF pins serial {want.serial}")
        minor = (
            "" if revision == want.revision else f" (its DCF's 0x{want.revision:08X}: minor only)"
        )
        self.log(
            f"{_label(n)}: vendor 0x{vendor:X} product 0x{product:X} revision 0x{revision:X}"
            f"{minor} serial {serial}"
        )
        return NodeReport(n.name, n.node_id, vendor, product, revision, serial)

    # -- 4. CiA 402 ---------------------------------------------------------------------------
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

    def _u32(self, n: plan.Node, index: int, sub: int) -> int:
        return int.from_bytes(self._upload(n, index, sub)[:4].ljust(4, b"\0"), "little")

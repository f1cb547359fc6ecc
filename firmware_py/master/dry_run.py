"""Check before moving: ``exo controller --dry-run``.

The boot as a run does it, short of powering a motor (``firmware_py.master.boot``): NMT reset
and every boot-up, each node's identity (0x1018: vendor, product, revision, serial) against
its DCF, and its DCF downloaded and every value read back (PDOs, heartbeats, the drives' CiA
402 objects). Then NMT start with the drives left in Switch on disabled, SYNC for a
few seconds with the controller's heartbeat on its period, and each node's PDOs and heartbeat
counted against the plan's rates; then each node's error history (0x1003) read, and NMT
Stopped. One row per node; the check passes only if every row does. No controlword is ever
sent: the drives cannot be enabled by it.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import can
import canopen
from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError

from firmware_py.canbus import plan
from firmware_py.canbus.transport import close_bus, open_bus
from firmware_py.master.boot import BootError, NetworkBoot

OBSERVE_S = 2.0  # SYNC running, PDOs and heartbeats counted
RATE_TOLERANCE = 0.1  # a PDO's rate within 10 % of the plan's
HEARTBEAT_TOLERANCE = 0.25  # a heartbeat's median period within 25 % of the plan's
LOCKSTEP_WAIT_S = 0.2  # lock-step: how long a SYNC's frames may take to come back


@dataclass
class NodeCheck:
    """One node's row of the dry run's table."""

    name: str
    node_id: int
    identity: str = "-"
    configuration: str = "-"
    pdos: list[str] = field(default_factory=list)
    heartbeat: str = "-"
    errors: str = "-"
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


def dry_run_on(
    can_spec: str | None,
    realtime: bool = False,
    log: Callable[[str], None] = print,
    dcf_files: Mapping[str, str | Path] | None = None,
) -> list[NodeCheck]:
    """The dry run as a program: open the bus, check the network, close the bus."""
    bus = open_bus(can_spec)
    try:
        return dry_run(canopen.Network(bus), log, realtime, dcf_files=dcf_files)
    finally:
        close_bus(bus)


def dry_run(
    network: canopen.Network,
    log: Callable[[str], None] = print,
    realtime: bool = False,
    observe_s: float = OBSERVE_S,
    dcf_files: Mapping[str, str | Path] | None = None,
) -> list[NodeCheck]:
    """Boot up to the drives' enabling, observe the running network, report every node.
    A DCF that cannot configure its node raises ``ConfigurationError`` before any frame."""
    boot = NetworkBoot(network, log=log, realtime=realtime, dcf_files=dcf_files)
    checks = {n.name: NodeCheck(n.name, n.node_id) for n in plan.SLAVES}
    boot.send_heartbeat()
    try:
        boot.reset_and_wait()
    except BootError as exc:
        for check in checks.values():
            check.problems.append(str(exc))
        return list(checks.values())
    for n in plan.SLAVES:
        _configure(boot, n, checks[n.name])
    boot.send_heartbeat()
    network.nmt.state = "OPERATIONAL"
    seen = _observe(network, boot, observe_s, realtime)
    for n in plan.SLAVES:
        _judge_traffic(n, checks[n.name], seen)
        _read_errors(boot, n, checks[n.name])
    network.nmt.state = "STOPPED"
    return list(checks.values())


def _configure(boot: NetworkBoot, n: plan.Node, check: NodeCheck) -> None:
    try:
        report = boot.check_identity(n)
        check.identity = (
            f"0x{report.vendor_id:X}/0x{report.product_code:X} rev 0x{report.revision:X} "
            f"serial {report.serial}"
        )
        boot.configure_node(n)
        check.configuration = f"{boot.dcf_file(n)} written, read back"
    except BootError as exc:
        check.problems.append(str(exc))
        if check.configuration == "-":
            check.configuration = "failed"


def _observe(
    network: canopen.Network, boot: NetworkBoot, seconds: float, realtime: bool
) -> dict[int, list[float]]:
    """SYNC at the control rate for ``seconds`` (of the wall clock in real time, of SYNC time
    in lock-step): the arrival time of every frame, by COB-ID."""
    bus: can.BusABC = network.bus
    dt = 1.0 / plan.CONTROL_RATE_HZ
    beat_every = plan.heartbeat_ms(plan.CONTROLLER) * plan.CONTROL_RATE_HZ // 1000
    sync = can.Message(arbitration_id=plan.SYNC_COB_ID, data=b"", is_extended_id=False)
    # lock-step over a transport: a SYNC's frames are waited for, but a PDO that did not come
    # once is not waited for again (it is reported; a missing node must not cost 0.2 s a SYNC)
    wait_s = 0.0 if realtime or getattr(bus, "delivers_at_once", False) else LOCKSTEP_WAIT_S
    given_up: set[int] = set()
    seen: dict[int, list[float]] = {}
    start = time.monotonic()
    for k in range(round(seconds / dt)):
        t = k * dt
        if realtime:
            while (wait := start + t - time.monotonic()) > 0.0:
                _take(bus.recv(wait), seen, time.monotonic() - start)
        bus.send(sync)
        if k % beat_every == 0:
            boot.send_heartbeat()
        expected = _synchronous_due(k + 1) - given_up
        got: set[int] = set()
        deadline = time.monotonic() + wait_s
        while (msg := bus.recv(max(deadline - time.monotonic(), 0.0))) is not None:
            _take(msg, seen, time.monotonic() - start if realtime else t)
            got.add(msg.arbitration_id)
            if expected <= got:
                deadline = 0.0  # this SYNC's frames are in: take what is queued, go on
        given_up |= expected - got
    return seen


def _synchronous_due(sync_count: int) -> set[int]:
    return {
        p.cob_id
        for p in plan.PDOS
        if p.trigger == "sync"
        and p.producer != plan.CONTROLLER.name
        and sync_count % p.every_n_sync == 0
    }


def _take(msg: can.Message | None, seen: dict[int, list[float]], stamp: float) -> None:
    if msg is not None and not (msg.is_error_frame or msg.is_remote_frame):
        seen.setdefault(msg.arbitration_id, []).append(stamp)


def _judge_traffic(n: plan.Node, check: NodeCheck, seen: dict[int, list[float]]) -> None:
    for pdo in plan.tpdos_of(n.name):
        times = seen.get(pdo.cob_id, [])
        span = times[-1] - times[0] if len(times) > 1 else 0.0
        rate = (len(times) - 1) / span if span > 0.0 else 0.0
        want = pdo.frames_per_second()
        check.pdos.append(f"{pdo.name} {rate:.0f}/s")
        if abs(rate - want) > RATE_TOLERANCE * want:
            check.problems.append(f"{pdo.name} at {rate:.1f} frames/s, the plan {want:.0f}")
    beats = seen.get(0x700 + n.node_id, [])
    periods = sorted(b - a for a, b in itertools.pairwise(beats))
    want_ms = plan.heartbeat_ms(n)
    if not periods:
        check.heartbeat = "none"
        check.problems.append(f"no heartbeat (the plan: every {want_ms} ms)")
        return
    median_ms = 1000.0 * periods[len(periods) // 2]
    check.heartbeat = f"{median_ms:.0f} ms"
    if abs(median_ms - want_ms) > HEARTBEAT_TOLERANCE * want_ms:
        check.problems.append(f"heartbeat every {median_ms:.0f} ms, the plan {want_ms} ms")


def _read_errors(boot: NetworkBoot, n: plan.Node, check: NodeCheck) -> None:
    """0x1003, the pre-defined error field: sub 0 the number of errors, then the newest."""
    sdo = boot.remote[n.name].sdo
    try:
        count = sdo.upload(0x1003, 0)[0]
    except SdoAbortedError as exc:
        check.errors = "no 0x1003" if exc.code == 0x06020000 else f"read refused: {exc}"
        return
    except SdoCommunicationError as exc:
        check.errors = "no answer"
        check.problems.append(f"0x1003 not read: {exc}")
        return
    if count == 0:
        check.errors = "none"
        return
    codes = []
    for sub in range(1, count + 1):
        entry = int.from_bytes(sdo.upload(0x1003, sub)[:4], "little")
        codes.append(f"0x{entry & 0xFFFF:04X}")  # the low 16 bits: the error code
    check.errors = ", ".join(codes)
    check.problems.append(f"{count} error(s) in 0x1003: {check.errors}")


def format_table(checks: list[NodeCheck]) -> str:
    """The dry run's table (Markdown), then one line per problem."""
    lines = [
        "| node | identity | configuration | PDOs seen | heartbeat | 0x1003 errors | result |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in checks:
        pdos = ", ".join(c.pdos) or "-"
        result = "ok" if c.ok else "FAIL"
        lines.append(
            f"| {c.name} ({c.node_id}) | {c.identity} | {c.configuration} | {pdos} | "
            f"{c.heartbeat} | {c.errors} | {result} |"
        )
    for c in checks:
        lines += [f"{c.name}: {p}" for p in c.problems]
    passed = all(c.ok for c in checks)
    lines.append("dry run passed: the network matches the plan" if passed else "dry run FAILED")
    return "\n".join(lines)

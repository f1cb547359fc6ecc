"""Real time on Linux: the process's priority and memory, its socket, and the SYNC's clock.

``exo controller --realtime`` on the exoskeleton's computer asks the kernel for what a 1 kHz
loop needs, and says on one line each what it got (a lab's first run is often without the
rights, and a silent fallback would be read later as jitter of the controller's own):

* **SCHED_FIFO** at a fixed priority (``os.sched_setscheduler``): the loop preempts every
  ordinary process. It needs ``CAP_SYS_NICE`` or an ``rtprio`` limit
  (``/etc/security/limits.conf``, or ``LimitRTPRIO=`` in the systemd unit);
* **mlockall** (current and future pages, through libc): no page fault in the loop. It needs
  ``CAP_IPC_LOCK`` or a large enough ``RLIMIT_MEMLOCK`` (``LimitMEMLOCK=infinity``);
* a **receive buffer** for a second of the bus's traffic on the SocketCAN socket (SO_RCVBUF,
  or SO_RCVBUFFORCE with ``CAP_NET_ADMIN``): a stalled cycle loses no frame;
* the **garbage collector in the slack** (``SlackCollector``): CPython's cyclic collector
  runs when allocations pass a threshold, wherever the loop is; measured on a 30-cycle run
  its young collections took 0.4 ms (median) to 6.7 ms, more than a cycle. In real time the
  objects of the boot are frozen (``gc.freeze``: never scanned again), automatic collection is
  off, and the young generations are collected by the loop itself while it waits for the next
  SYNC, when they are due;
* the **SYNC from the kernel**: python-can's ``send_periodic`` on a SocketCAN bus is the
  broadcast manager (BCM), which sends the SYNC on the kernel's timer whatever the Python
  process is doing; the master then starts each cycle when that SYNC comes back on its own
  socket (``KernelSync``). On another transport (the hub, the in-memory bus) python-can's
  fallback is a Python thread, no better than the master's own timing (``PythonSync``).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import gc
import os
import socket
import time
from dataclasses import dataclass, field

import can

FIFO_PRIORITY = 80  # above the kernel's threaded IRQs' default of 50, below its watchdogs
MCL_CURRENT, MCL_FUTURE = 1, 2
SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", 33)
#: the kernel's accounting of one received CAN frame (its sk_buff), bytes: the buffer a
#: second of frames needs is about this times the frame rate
BYTES_PER_QUEUED_FRAME = 1024


def set_fifo_priority(priority: int = FIFO_PRIORITY) -> str:
    """SCHED_FIFO for this process; the line says whether it was granted."""
    if not hasattr(os, "sched_setscheduler"):
        return "SCHED_FIFO: not available on this system: running at the default priority"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        return (
            f"SCHED_FIFO {priority}: not permitted (needs CAP_SYS_NICE or an rtprio limit, "
            "e.g. LimitRTPRIO=99 in the systemd unit): running at the default priority"
        )
    except OSError as exc:
        return f"SCHED_FIFO {priority}: refused ({exc.strerror}): running at the default priority"
    return f"SCHED_FIFO {priority}: granted"


def lock_memory() -> str:
    """mlockall(MCL_CURRENT | MCL_FUTURE); the line says whether it was granted."""
    name = ctypes.util.find_library("c")
    if name is None:
        return "mlockall: no C library found: pages may fault in the loop"
    libc = ctypes.CDLL(name, use_errno=True)
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
        return "mlockall: granted (no page faults in the loop)"
    code = ctypes.get_errno()
    why = {
        errno.EPERM: "not permitted (needs CAP_IPC_LOCK)",
        errno.ENOMEM: "RLIMIT_MEMLOCK too small (LimitMEMLOCK=infinity in the systemd unit)",
    }.get(code, os.strerror(code))
    return f"mlockall: {why}: pages may fault in the loop"


def enlarge_receive_buffer(bus: can.BusABC, frames_per_s: float) -> str:
    """A receive buffer for a second of ``frames_per_s`` on the bus's SocketCAN socket."""
    sock = getattr(bus, "socket", None)
    if not isinstance(sock, socket.socket):
        return "receive buffer: not a SocketCAN socket (this transport buffers on its own)"
    want = int(frames_per_s * BYTES_PER_QUEUED_FRAME)
    try:
        sock.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, want)  # beyond rmem_max, if root
        how = "SO_RCVBUFFORCE"
    except OSError:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, want)
        how = "SO_RCVBUF"
    got = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)  # the kernel doubles it
    enough = "" if got >= want else " (short: raise net.core.rmem_max, or run with CAP_NET_ADMIN)"
    return f"receive buffer: {got // 1024} KiB for {want // 1024} KiB asked ({how}){enough}"


def has_kernel_timer(bus: can.BusABC) -> bool:
    """Whether ``send_periodic`` on this bus is the kernel's (SocketCAN's broadcast manager)
    and not python-can's fallback thread."""
    # through a proxy (``RecordedBus``) the attribute is the wrapped bus's own
    bound = getattr(bus, "_send_periodic_internal", None)
    own = getattr(bound, "__func__", None)
    return own is not None and own is not can.BusABC._send_periodic_internal


class SyncUnavailable(ValueError):
    """``--sync kernel`` on a bus without the kernel's timer."""


@dataclass
class SyncSource:
    """Where the cycle's SYNC comes from: ``"python"`` (the master sends it on its own clock)
    or ``"kernel"`` (the broadcast manager sends it; the master waits for it)."""

    kind: str
    line: str


def choose_sync(bus: can.BusABC, asked: str) -> SyncSource:
    """``asked``: ``auto`` (the kernel's where the bus has it), ``kernel`` or ``python``."""
    kernel = has_kernel_timer(bus)
    if asked == "kernel" and not kernel:
        raise SyncUnavailable(
            f"--sync kernel: {bus.channel_info} has no kernel timer (SocketCAN's broadcast "
            "manager); use --sync python"
        )
    if asked == "python" or (asked == "auto" and not kernel):
        why = "asked for" if asked == "python" else "no kernel timer on this bus"
        return SyncSource("python", f"SYNC: sent by the master on its own clock ({why})")
    return SyncSource("kernel", "SYNC: sent by the kernel's broadcast manager (send_periodic)")


def prepare(bus: can.BusABC, frames_per_s: float) -> list[str]:
    """Everything above that the process can have; one line each."""
    return [set_fifo_priority(), lock_memory(), enlarge_receive_buffer(bus, frames_per_s)]


@dataclass
class SlackCollector:
    """The cyclic garbage collector, run by the loop between cycles instead of by CPython
    within them. ``collect_if_due`` takes the young generation (and the middle one every
    ``middle_every`` young collections, as CPython's thresholds would) once enough objects
    were allocated: in the wait for the next SYNC (``slack``), or, for a loop that has had
    no slack for ``overdue_factor`` times as long, wherever it is (memory stays bounded).
    The old generation, the boot's objects, is frozen and not scanned."""

    young_threshold: int = gc.get_threshold()[0]
    middle_every: int = gc.get_threshold()[1]
    overdue_factor: int = 10
    collections: int = 0
    longest_s: float = 0.0
    _was_enabled: bool = field(default=True, repr=False)

    def begin(self) -> None:
        self._was_enabled = gc.isenabled()
        gc.collect()
        gc.freeze()
        gc.disable()

    def collect_if_due(self, slack: bool = True) -> None:
        allocated = gc.get_count()[0]
        if allocated < self.young_threshold:
            return
        if not slack and allocated < self.overdue_factor * self.young_threshold:
            return
        start = time.perf_counter()
        self.collections += 1
        gc.collect(1 if self.collections % self.middle_every == 0 else 0)
        self.longest_s = max(self.longest_s, time.perf_counter() - start)

    def end(self) -> None:
        gc.unfreeze()
        if self._was_enabled:
            gc.enable()

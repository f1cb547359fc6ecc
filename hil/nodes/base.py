"""What every emulated CANopen node shares: the parts the ``canopen`` LocalNode does not do.

``canopen.LocalNode`` gives an SDO server over an object dictionary, an NMT slave and an EMCY
producer. It does not process PDOs (no RPDO is written into the dictionary, no TPDO is sent on
SYNC), and its heartbeat runs on a wall-clock thread. Here, built once for all emulated nodes:

* **PDOs** (CiA 301 section 7.2.2): RPDO and TPDO communication and mapping parameters are read
  from the node's own dictionary, so whatever the master configured by SDO is what runs.
  Synchronous RPDOs (transmission types 0-240) are buffered and written into the dictionary at
  the next SYNC; event-driven ones (254, 255) at once. Synchronous TPDOs are sampled and sent on
  every n-th SYNC. PDOs run only in NMT Operational. A short RPDO is not processed and raises
  EMCY 0x8210. UNSIGNED8 dummy entries (index 0x0005) skip a byte.
* **Heartbeat on simulated time**: the producer period (0x1017) counts in the node's own clock,
  advanced by the SYNCs in lock-step and by the wall clock in real time.
* **Heartbeat consumer** (0x1016): a monitored node silent for longer than its time raises
  EMCY 0x8130 and calls ``on_heartbeat_lost``.
* **EMCY with history**: each error sets the error register (0x1001), pushes onto the
  pre-defined error field (0x1003, newest at sub 1) and sends the EMCY frame.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import FunctionType

import can
import canopen
from canopen.nmt import NmtSlave
from canopen.objectdictionary import ObjectDictionary
from canopen.sdo.exceptions import SdoAbortedError

from firmware_py.canbus import plan
from firmware_py.canbus.frame import DataFrame
from hil.nodes.download_check import DUMMY_INDICES, check_download, variable
from hil.nodes.sdo_server import RobustSdoServer

EMCY_PDO_LENGTH = 0x8210
EMCY_HEARTBEAT = 0x8130
ERROR_REGISTER_GENERIC = 0x01
ERROR_REGISTER_COMMUNICATION = 0x10
NMT_OPERATIONAL = 5
NMT_PRE_OPERATIONAL = 127


class SimTimeNmtSlave(NmtSlave):
    """canopen's NMT slave with its periodic heartbeat thread replaced by simulated time, and
    with the resets of CiA 301: canopen only sets the state to Initialising, where a real node
    resets its dictionary, sends its boot-up frame and enters Pre-operational."""

    def __init__(self, node_id: int, local_node, on_reset) -> None:
        super().__init__(node_id, local_node)
        self._on_reset = on_reset
        self.bus_off = False  # an injected fault: the node takes no frame

    def on_command(self, can_id, data, timestamp) -> None:
        if len(data) != 2 or self.bus_off:  # NMT node control is two bytes (CiA 301)
            return
        cmd, node_id = struct.unpack_from("BB", data)
        if node_id in (self.id, 0) and cmd in (0x81, 0x82):
            self._on_reset(application=cmd == 0x81)
            self.send_command(0x81)  # Initialising: the boot-up frame
            self.send_command(0x80)  # Pre-operational, heartbeat from 0x1017
            return
        super().on_command(can_id, data, timestamp)

    def start_heartbeat(self, heartbeat_time_ms: int) -> None:
        self._heartbeat_time_ms = heartbeat_time_ms

    def stop_heartbeat(self) -> None:
        self._heartbeat_time_ms = 0

    def update_heartbeat(self) -> None:
        """Nothing to update: each heartbeat reads the NMT state when it is sent."""

    @property
    def heartbeat_ms(self) -> int:
        return self._heartbeat_time_ms


@dataclass(slots=True)
class _PdoConfig:
    """One valid PDO as the dictionary configures it, compiled for the hot path."""

    cob_id: int
    transmission_type: int
    entries: list[tuple[int, int, int]]  # (index, subindex, bytes)
    length: int = 0
    # RPDO: (index, subindex, offset, bytes, plain); plain objects are written straight into
    # the dictionary (see EmulatedNode._apply_rpdo)
    writes: tuple[tuple[int, int, int, int, bool], ...] = ()
    inhibit_s: float = 0.0  # TPDO: the least time between two frames (0x18xx sub 3)
    #: transmission types 0-240: taken on (RPDO) or sent at (TPDO) a SYNC
    synchronous: bool = field(init=False)
    #: a cyclic synchronous TPDO (types 1-240) goes out every n-th SYNC; 0: not cyclic
    every_n_sync: int = field(init=False)
    #: TPDO: each mapped object's key in the node's value cache (``cache_key``), its size
    sampled: tuple[tuple[int, int], ...] = field(init=False)

    def __post_init__(self) -> None:
        self.synchronous = self.transmission_type <= 240
        self.every_n_sync = self.transmission_type if self.synchronous else 0
        self.sampled = tuple((cache_key(i, s), size) for i, s, size in self.entries)


def cache_key(index: int, subindex: int) -> int:
    """An object's key in a node's value cache: one int, where an ``(index, subindex)`` tuple
    would be built and hashed on every store and read (a dozen a SYNC per node)."""
    return index << 8 | subindex


def _own_copy(function: FunctionType) -> FunctionType:
    """The same function over a copy of its code object (see ``EmulatedNode.__init_subclass__``)."""
    copy = FunctionType(
        function.__code__.replace(),
        function.__globals__,
        function.__name__,
        function.__defaults__,
        function.__closure__,
    )
    copy.__kwdefaults__ = function.__kwdefaults__
    copy.__qualname__ = function.__qualname__
    copy.__doc__ = function.__doc__
    copy.__annotations__ = function.__annotations__
    return copy


_FRAME_DATA = bytearray()  # bytearray.join builds a bytearray: no copy when it becomes a frame


class EmulatedNode:
    """A LocalNode with PDOs, simulated-time heartbeat and EMCY history."""

    # Slotted, and so is each kind of node: a drive's 39 attributes are past the 30 beyond
    # which CPython 3.11 no longer specialises their loads, read on every frame and SYNC
    # (2.5 % of a lock-step cycle, counted). A test patches a method on the class.
    # fmt: off
    __slots__ = (
        "_cache", "_consumed", "_cyclic_tpdos", "_event_sent", "_events_due",
        "_next_clock_check", "_next_heartbeat_ms", "_pending", "_rpdos", "_sync_count",
        "_tpdos", "_transmit", "bus_off", "heartbeat_lost", "heartbeat_muted", "name",
        "network", "node", "on_config_change", "serial", "spec", "t",
    )
    # fmt: on

    #: Objects whose writes the device reacts to (``on_object_written``): an RPDO writes them
    #: through canopen's ``LocalNode.set_data`` and its callbacks; any other mapped object is
    #: stored directly, which at 1 kHz per drive costs a fifth as much.
    WATCHED_OBJECTS: frozenset[int] = frozenset()

    def __init_subclass__(cls, **kwargs) -> None:
        """Each kind of node runs the methods it inherits from here as code of its own.

        CPython 3.11 specialises each instruction of a function for the one type it last saw
        (``self``'s attribute loads, its method calls), and a node set steps three kinds of
        node in turn every SYNC: in one shared function every switch of kind misses its
        caches. A copy of the function's code per class has caches of its own; the code, its
        lines and its behaviour are the same. 2.1 % of a lock-step cycle's instructions,
        counted (``tools/bench_compare.py --instructions``)."""
        super().__init_subclass__(**kwargs)
        for name, shared in vars(EmulatedNode).items():
            if isinstance(shared, FunctionType) and getattr(cls, name) is shared:
                setattr(cls, name, _own_copy(shared))

    def __init__(self, spec: plan.Node, od: str | Path | ObjectDictionary, serial: int = 1) -> None:
        self.spec = spec
        self.serial = serial
        self.name = spec.name
        node_id = spec.node_id
        self.node = canopen.LocalNode(node_id, od if isinstance(od, ObjectDictionary) else str(od))
        # Replace the wall-clock heartbeat (LocalNode registered the old slave's write callback).
        old = self.node.nmt
        self.node._write_callbacks.remove(old.on_write)
        self.node.nmt = SimTimeNmtSlave(node_id, self.node, self._reset)
        self.node.add_write_callback(self.node.nmt.on_write)
        # canopen's SDO server crashes on some malformed requests (hil.nodes.sdo_server)
        self.node.sdo = RobustSdoServer(0x600 + node_id, 0x580 + node_id, self.node)
        self.node.sdo.check_download = self.check_download
        self.node.add_write_callback(self._on_od_write)
        self.node.add_read_callback(self._identity)
        self.network: canopen.Network | None = None
        self._transmit: Callable[[can.Message], None] | None = None  # the network bus's send
        self.on_config_change = lambda: None  # set by the node set: its frame routes are stale
        self.t = 0.0
        self._next_heartbeat_ms = 0
        self._next_clock_check = -1.0  # no heartbeat is due before this time
        self._rpdos: dict[int, _PdoConfig] | None = None
        self._tpdos: list[_PdoConfig] | None = None
        self._cyclic_tpdos: list[_PdoConfig] = []  # the TPDOs sent every n-th SYNC
        self._pending: dict[int, bytes] = {}
        self._sync_count = 0
        # event-driven TPDOs (types 254, 255): asked for by the device, sent at the first SYNC
        # period their inhibit time allows; COB-ID -> the time each last went out
        self._events_due = False
        self._event_sent: dict[int, float] = {}
        # node id -> (consumer time, ms; the node's clock_ms when its heartbeat was last seen,
        # None before the first: CiA 301's consumer starts monitoring with the first heartbeat)
        self._consumed: dict[int, tuple[int, int | None]] = {}
        self.heartbeat_lost: set[int] = set()
        self.heartbeat_muted = False  # an injected fault: the heartbeat producer stopped
        self.bus_off = False  # an injected fault: the CAN controller sends and takes nothing
        # Raw values by ``cache_key(index, subindex)``: LocalNode.get_data walks the dictionary
        # and every read callback, too slow for several reads per node per millisecond.
        self._cache: dict[int, bytes] = {}

    def _identity(self, index: int, subindex: int, od) -> int | None:
        """0x1018 from the plan's node (vendor, product, revision) and this unit's serial."""
        if index != 0x1018:
            return None
        identity = {
            1: self.spec.vendor_id,
            2: self.spec.product_code,
            3: self.spec.revision,
            4: self.serial,
        }
        return identity.get(subindex)

    # -- network --------------------------------------------------------------------------------
    def attach(self, network: canopen.Network) -> None:
        self.network = network
        self._transmit = network.bus.send
        network[self.node.id] = self.node  # Network.__setitem__ associates the node
        self.boot()

    def boot(self) -> None:
        """Power-on: Initialisation, boot-up message, Pre-operational."""
        self.node.nmt.send_command(0x81)  # reset: state 0, sends the boot-up frame
        self.node.nmt.send_command(0x80)  # -> pre-operational, starts the heartbeat
        self._next_heartbeat_ms = self.clock_ms
        self._next_clock_check = -1.0

    def _reset(self, application: bool) -> None:
        """NMT reset node (application: the whole dictionary) or reset communication."""
        store = self.node.data_store
        for index in list(store):
            if application or 0x1000 <= index <= 0x1FFF:
                del store[index]
        self._cache.clear()
        self._invalidate_config()
        self._pending.clear()
        self._consumed.clear()
        self._events_due = False
        self._event_sent.clear()
        self.clear_heartbeat_loss()
        self.device_reset(application)

    def check_download(self, index: int, subindex: int, data: bytes) -> None:
        """An SDO download, before it is written: CiA 301's and the dictionary's rules
        (``hil.nodes.download_check``), then the device's own (``check_device_value``)."""
        check_download(self.node.object_dictionary, self.raw, index, subindex, data)
        self.check_device_value(index, subindex, data)

    def check_device_value(self, index: int, subindex: int, data: bytes) -> None:
        """Override: raise ``SdoAbortedError(0x06090030)`` for a value the device refuses."""

    def go_bus_off(self) -> None:
        """The CAN controller leaves the bus (an injected fault): no frame out, none taken
        (PDOs, SDO, NMT); the device and its clock run on."""
        self.bus_off = True
        self.node.sdo.bus_off = True
        self.node.nmt.bus_off = True

    def device_reset(self, application: bool) -> None:
        """Override: the device's own state after an NMT reset."""

    @property
    def nmt_state(self) -> int:
        return self.node.nmt._state

    def on_frame(self, cob_id: int, data: bytes) -> None:
        """Every frame on the bus that is not SYNC (PDOs, heartbeats)."""
        rpdos = self._rpdos if self._rpdos is not None else self._pdo_config()[0]
        cfg = rpdos.get(cob_id)
        if cfg is not None and self.node.nmt._state == NMT_OPERATIONAL:
            if cfg.synchronous:
                self._pending[cob_id] = bytes(data)
            else:
                self._apply_rpdo(cfg, bytes(data))
        elif 0x701 <= cob_id <= 0x77F:
            self._heartbeat_seen(cob_id - 0x700)

    def on_sync(self, t: float) -> None:
        """A SYNC at simulated time ``t``: actuate RPDOs, let the device step, send TPDOs."""
        if t >= self._next_clock_check:
            self.advance(t)
        else:
            self.t = t  # no heartbeat due: the clock only moves
        rpdos, tpdos = self._rpdos, self._tpdos
        if rpdos is None or tpdos is None:
            rpdos, tpdos = self._pdo_config()
        operational = self.node.nmt._state == NMT_OPERATIONAL
        if self._pending:
            if operational:
                for cob_id, data in self._pending.items():
                    cfg = rpdos.get(cob_id)
                    if cfg is not None:
                        self._apply_rpdo(cfg, data)
            self._pending.clear()
        self.device_step(t)
        count = self._sync_count = self._sync_count + 1
        if operational:
            for cfg in self._cyclic_tpdos:
                if count % cfg.every_n_sync == 0:
                    self._send(cfg.cob_id, self._sample_tpdo(cfg))
            if self._events_due:
                self._send_events(t, tpdos)

    def request_event_tpdos(self) -> None:
        """The device has a new value for its event-driven TPDOs (CiA 301 types 254 and 255:
        "the event is device-specific"): they go out in this SYNC period, or as soon as their
        inhibit time has passed, with the values current then."""
        self._events_due = True

    def _send_events(self, t: float, tpdos: list[_PdoConfig]) -> None:
        held = False
        sent = self._event_sent
        for cfg in tpdos:
            if cfg.synchronous:
                continue
            last = sent.get(cfg.cob_id)
            if last is not None and t - last < cfg.inhibit_s - 1e-9:
                held = True
                continue
            sent[cfg.cob_id] = t
            self._send(cfg.cob_id, self._sample_tpdo(cfg))
        self._events_due = held

    @property
    def clock_ms(self) -> int:
        """The node's clock in whole milliseconds, the unit of 0x1016 and 0x1017. Counting
        in float seconds drifts: 0.201 + 0.1 is above 0.301, and every tenth heartbeat of a
        100 ms producer came a SYNC late."""
        return round(self.t * 1000.0)

    def advance(self, t: float) -> None:
        """Move the node's clock: heartbeat production and consumption."""
        self.t = t
        if t < self._next_clock_check:
            return  # nothing can be due yet (the check is never later than the first due time)
        now = self.clock_ms
        period = self.node.nmt.heartbeat_ms
        if period > 0 and now >= self._next_heartbeat_ms:
            if not self.heartbeat_muted:
                self._send(0x700 + self.node.id, bytes([self.nmt_state]))
            self._next_heartbeat_ms = now + period
        due = self._next_heartbeat_ms if period > 0 else float("inf")
        for node_id, (time_ms, seen) in self._consumed.items():
            if not time_ms or seen is None or node_id in self.heartbeat_lost:
                continue  # no consumer, not armed yet, or already reported
            if now - seen > time_ms:
                self.heartbeat_lost.add(node_id)
                self.emcy(
                    EMCY_HEARTBEAT, ERROR_REGISTER_COMMUNICATION, struct.pack("<B4x", node_id)
                )
                self.on_heartbeat_lost(node_id)
            else:
                # a heartbeat seen later only moves this deadline on: checking early is safe
                due = min(due, seen + time_ms + 1)
        self._next_clock_check = (due - 0.5) / 1000.0  # when clock_ms first reaches ``due``

    def clear_heartbeat_loss(self) -> None:
        """Monitor every consumed heartbeat again (a reset, a fault reset)."""
        self.heartbeat_lost.clear()
        self._next_clock_check = -1.0

    def device_step(self, t: float) -> None:
        """Override: the device's own work at each SYNC (sampling, physics)."""

    def on_heartbeat_lost(self, node_id: int) -> None:
        """Override: the device's reaction to a lost heartbeat."""

    # -- EMCY -----------------------------------------------------------------------------------
    def emcy(
        self, code: int, register_bits: int = ERROR_REGISTER_GENERIC, data: bytes = b""
    ) -> None:
        # CiA 301: bit 0 (generic error) is set whenever any error is
        register = self.error_register | register_bits | ERROR_REGISTER_GENERIC
        self._store(0x1001, 0, bytes([register]))
        history = self._history()
        history.insert(0, code)
        size = self._history_size()
        history = history[:size]
        for i, value in enumerate(history, start=1):
            self._store(0x1003, i, struct.pack("<I", value))
        self._store(0x1003, 0, bytes([len(history)]))
        if self.network is not None and not self.bus_off:
            self.node.emcy.send(code, register, data[:5].ljust(5, b"\0"))

    def clear_errors(self) -> None:
        """Error reset: register 0 and the EMCY 'no error' frame."""
        self._store(0x1001, 0, b"\0")
        if self.network is not None:
            self.node.emcy.reset()

    @property
    def error_register(self) -> int:
        return self.node.get_data(0x1001, 0)[0]

    def _history(self) -> list[int]:
        count = self.node.get_data(0x1003, 0)[0]
        return [struct.unpack("<I", self.node.get_data(0x1003, i))[0] for i in range(1, count + 1)]

    def _history_size(self) -> int:
        return max(s for s in self.node.object_dictionary[0x1003].subindices)

    # -- PDO engine -----------------------------------------------------------------------------
    def _on_od_write(self, index: int, subindex: int, od, data: bytes) -> None:
        """Every write through canopen (SDO, watched RPDO objects): cache, configuration."""
        self._cache[cache_key(index, subindex)] = bytes(data)
        if 0x1400 <= index <= 0x1BFF:
            self._invalidate_config()  # re-read at the next use
        elif index == 0x1016:
            self._consumed.clear()
            self._invalidate_config()  # re-read the consumer list too
        elif index == 0x1017:
            self._next_clock_check = -1.0  # the producer time changed
        if index in self.WATCHED_OBJECTS:
            self.on_object_written(index, subindex, bytes(data))

    def on_object_written(self, index: int, subindex: int, data: bytes) -> None:
        """Override: the device's reaction to a write of one of its ``WATCHED_OBJECTS``."""

    def _invalidate_config(self) -> None:
        self._rpdos = self._tpdos = None
        self._next_clock_check = -1.0
        self.on_config_change()

    def _pdo_config(self) -> tuple[dict[int, _PdoConfig], list[_PdoConfig]]:
        if self._rpdos is None or self._tpdos is None:
            self._load_pdo_config()
        assert self._rpdos is not None and self._tpdos is not None
        return self._rpdos, self._tpdos

    def listened_cob_ids(self) -> set[int]:
        """The non-SYNC frames this node takes: its RPDOs and the heartbeats it consumes."""
        rpdos, _ = self._pdo_config()
        return set(rpdos) | {0x700 + node_id for node_id in self._consumed}

    def _load_pdo_config(self) -> None:
        self._rpdos = {}
        self._tpdos = []
        od = self.node.object_dictionary
        for comm, mapping, target in ((0x1400, 0x1600, "r"), (0x1800, 0x1A00, "t")):
            for i in range(512):
                if comm + i not in od:
                    break
                cfg = self._read_pdo(comm + i, mapping + i, target)
                if cfg is None:
                    continue
                if target == "r":
                    self._rpdos[cfg.cob_id] = cfg
                else:
                    self._tpdos.append(cfg)
        self._cyclic_tpdos = [cfg for cfg in self._tpdos if cfg.every_n_sync]
        if 0x1016 in od:
            for s in range(1, self._u8(0x1016, 0) + 1):
                raw = self._u32(0x1016, s)
                node_id, time_ms = (raw >> 16) & 0x7F, raw & 0xFFFF
                if node_id and time_ms:
                    self._consumed.setdefault(node_id, (time_ms, None))

    def _read_pdo(self, comm: int, mapping: int, target: str) -> _PdoConfig | None:
        """One PDO as its parameters stand; None where it is not valid, or cannot be: a
        parameter with no value (Elmo's own DCF gives RPDO 2 no 0x1601:0 until a master
        writes one) or a mapping longer than a CAN frame carries nothing to send or take."""
        try:
            cob = self._u32(comm, 1)
            if cob & 0x80000000:
                return None  # PDO not valid
            entries = []
            for s in range(1, self._u8(mapping, 0) + 1):
                raw = self._u32(mapping, s)
                entries.append((raw >> 16, (raw >> 8) & 0xFF, (raw & 0xFF) // 8))
            inhibit = 0.0
            if target == "t" and self._has(comm, 3):
                inhibit = self._u16(comm, 3) * 1e-4  # 100 us units
            transmission_type = self._u8(comm, 2)
        except (SdoAbortedError, KeyError, IndexError, struct.error):
            return None
        length = sum(e[2] for e in entries)
        if length > 8:
            return None
        return _PdoConfig(
            cob & 0x7FF,
            transmission_type,
            entries,
            length=length,
            writes=self._compile_writes(entries) if target == "r" else (),
            inhibit_s=inhibit,
        )

    def _compile_writes(
        self, entries: list[tuple[int, int, int]]
    ) -> tuple[tuple[int, int, int, int, bool], ...]:
        """Where each mapped object of an RPDO goes. An object is *plain* when it exists with
        the mapped size and nothing watches it: the RPDO stores it directly. Anything else
        goes through ``LocalNode.set_data``, with its checks and callbacks."""
        od = self.node.object_dictionary
        watched = self.WATCHED_OBJECTS | {0x1016, 0x1017}
        writes, offset = [], 0
        for index, subindex, size in entries:
            if index not in DUMMY_INDICES:
                var = variable(od, index, subindex)
                plain = (
                    var is not None
                    and len(var) == 8 * size
                    and index not in watched
                    and not 0x1400 <= index <= 0x1BFF
                )
                writes.append((index, subindex, offset, size, plain))
            offset += size
        return tuple(writes)

    def _heartbeat_seen(self, node_id: int) -> None:
        if node_id in self._consumed:
            time_ms, seen = self._consumed[node_id]
            self._consumed[node_id] = (time_ms, self.clock_ms)
            if seen is None:
                self._next_clock_check = -1.0  # armed: its deadline joins the clock's checks

    def _apply_rpdo(self, cfg: _PdoConfig, data: bytes) -> None:
        if len(data) < cfg.length:
            self.emcy(EMCY_PDO_LENGTH, ERROR_REGISTER_COMMUNICATION)
            return
        for index, subindex, offset, size, plain in cfg.writes:
            value = data[offset : offset + size]  # bytes: the dictionary keeps it
            if plain:
                self._store(index, subindex, value)
            else:
                self.node.set_data(index, subindex, value)

    def _sample_tpdo(self, cfg: _PdoConfig) -> bytearray:
        """The TPDO's data now, joined straight into the bytearray a frame holds."""
        cache = self._cache
        parts = []
        for key, size in cfg.sampled:
            value = cache.get(key)
            if value is None:
                value = self.raw(key >> 8, key & 0xFF)
            parts.append(value[:size])
        return _FRAME_DATA.join(parts)

    def raw(self, index: int, subindex: int) -> bytes:
        """The object's current value as bytes (cached; kept current by every write)."""
        key = index << 8 | subindex  # cache_key, inline: twice a SYNC per drive
        value = self._cache.get(key)
        if value is None:
            value = self._cache[key] = self.node.get_data(index, subindex)
        return value

    # -- helpers --------------------------------------------------------------------------------
    def _send(self, cob_id: int, data: bytes | bytearray) -> None:
        """A PDO or heartbeat, straight onto the network's bus. canopen's ``send_message``
        takes a lock and checks a notifier thread for errors on every frame; a node set is
        driven by one thread and has no notifier, so both are left out (its SDO, NMT and EMCY
        frames still go through canopen)."""
        transmit = self._transmit
        if transmit is not None and not self.bus_off:
            transmit(DataFrame(cob_id, data))

    def _store(self, index: int, subindex: int, data: bytes) -> None:
        """Write the device's own value (no access check, no callbacks)."""
        store = self.node.data_store
        if index in store:
            store[index][subindex] = data
        else:
            store[index] = {subindex: data}
        self._cache[index << 8 | subindex] = data  # cache_key, inline: a dozen times a SYNC

    def _u8(self, index: int, subindex: int) -> int:
        return self.raw(index, subindex)[0]

    def _u16(self, index: int, subindex: int) -> int:
        return int.from_bytes(self.raw(index, subindex)[:2].ljust(2, b"\0"), "little")

    def _has(self, index: int, subindex: int) -> bool:
        return variable(self.node.object_dictionary, index, subindex) is not None

    def _u32(self, index: int, subindex: int) -> int:
        raw = self.raw(index, subindex)
        return int.from_bytes(raw[:4].ljust(4, b"\0"), "little")

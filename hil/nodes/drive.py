"""An Elmo Gold drive on CANopen: CiA 402 device control in profile velocity mode.

Runs on either dictionary: the project's ``exo_drive.eds`` or Elmo's own ``elmo_gold.dcf``.
The device side of CiA 402:

* the full state machine (``firmware_py.canbus.cia402``), stepped on every controlword write,
  whether by SDO or by RPDO, with fault reset on the rising edge of bit 7;
* profile velocity mode (0x6060 = 3): the target velocity (0x60FF) is followed through the
  profile acceleration and deceleration (0x6083, 0x6084), limited to the max profile velocity
  (0x607F, in the units of 0x60FF); a quick stop with quick-stop option code 0 (0x605A:
  "disable drive function") frees the motor at once, with 1-3 it decelerates at 0x6085 first,
  and both end in Switch on disabled;
* faults (an injected one, or a lost heartbeat of the master) go through Fault reaction active
  (the motor is stopped at the quick-stop deceleration) into Fault, with 0x603F, the EMCY and
  the 0x1003 history set;
* the motor is powered only in Operation enabled, Quick stop active and Fault reaction active:
  anywhere else the motor is free and the cable goes slack.

Position and velocity are in encoder counts, as Elmo's default user units; the plant behind the
drive works in cable millimetres through ``DriveScaling``.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Protocol

from canopen.sdo.exceptions import SdoAbortedError

from firmware_py.canbus import cia402
from firmware_py.canbus.cia402 import (
    FAULT,
    FAULT_REACTION_ACTIVE,
    NOT_READY_TO_SWITCH_ON,
    OPERATION_ENABLED,
    QUICK_STOP_ACTIVE,
    SWITCH_ON_DISABLED,
    State,
)
from firmware_py.canbus.plan import DriveScaling, Node
from hil.nodes.base import ERROR_REGISTER_GENERIC, EmulatedNode
from hil.nodes.download_check import VALUE_RANGE

I32 = struct.Struct("<i")
U32 = struct.Struct("<I")
# tuples, not sets: ``in`` tests identity first, a set would hash the Enum in Python
POWERED = tuple(s for s in State if cia402.drive_is_powered(s))
STOPPING = (QUICK_STOP_ACTIVE, FAULT_REACTION_ACTIVE)
EMCY_OVERCURRENT = 0x2310
EMCY_HEARTBEAT_FAULT = 0x8130
EMCY_BUS_OFF = 0x8140  # CiA 301: (recovered from) bus off
ABORT_FAULT, ABORT_DISABLE_VOLTAGE, ABORT_QUICK_STOP = 1, 2, 3  # 0x6007 (0: no action)
ERROR_REGISTER_CURRENT = 0x02
SUPPORTED_MODES = (cia402.PROFILE_VELOCITY_MODE,)
#: 0x606D velocity window, 0x606E its time (ms), 0x606F velocity threshold, 0x6070 its time
VELOCITY_WINDOW_OBJECTS = (0x606D, 0x606E, 0x606F, 0x6070)  # 0x6060 values this emulator runs
QUICK_STOP_OPTIONS = range(9)  # 0x605A: CiA 402 defines 0-8
QUICK_STOP_DISABLE_DRIVE = 0  # 0x605A = 0: the power stage off at once, no ramp
MAX_PROFILE_VELOCITY = 0x607F
#: profile acceleration, profile deceleration, quick stop deceleration (counts/s^2)
PROFILE_RAMPS = (0x6083, 0x6084, 0x6085)


class CablePort(Protocol):
    """The physics behind a drive: move the cable, report where it is."""

    def drive_step(
        self, t: float, dt: float, speed_mm_s: float, powered: bool, current_limit_a: float
    ) -> tuple[float, float, float]:
        """Advance to ``t``; returns (retraction mm, speed mm/s, motor current A)."""
        ...


class DriveEmulator(EmulatedNode):
    # fmt: off
    __slots__ = (
        "_controlword", "_last_t", "_max_velocity", "_mode", "_near_target_since",
        "_near_zero_since", "_ramps", "_stored_max_permille", "_stored_rated_ma",
        "_velocity_bits", "_windows", "current_a", "current_limit_a", "port", "scaling",
        "state", "velocity_demand",
    )
    # fmt: on

    # controlword, modes of operation, max current, motor rated current, velocity window and
    # threshold with their times, the profile's ramps
    WATCHED_OBJECTS = frozenset(
        {
            0x6040,
            0x6060,
            0x6073,
            0x6075,
            MAX_PROFILE_VELOCITY,
            *VELOCITY_WINDOW_OBJECTS,
            *PROFILE_RAMPS,
        }
    )

    def __init__(
        self,
        spec: Node,
        od: str | Path,
        port: CablePort,
        scaling: DriveScaling | None = None,
        serial: int = 1,
        rated_current_a: float = 4.0,
        current_limit_a: float = 7.0,
    ) -> None:
        super().__init__(spec, od, serial)
        self.port = port
        self.scaling = scaling or DriveScaling()
        self.state = NOT_READY_TO_SWITCH_ON
        self.velocity_demand = 0.0  # counts/s after the profile ramp
        self.current_a = 0.0
        # the drive's stored motor settings (its flash): 0x6075 in mA, 0x6073 per mille of it
        self._stored_rated_ma = round(1000.0 * rated_current_a)
        self._stored_max_permille = round(1000.0 * current_limit_a / rated_current_a)
        self.current_limit_a = current_limit_a
        self._controlword = 0
        self._last_t: float | None = None
        # profile velocity mode's statusword bits: since when the actual velocity has been
        # within the velocity window of the target (bit 10) and within the threshold of 0
        # (bit 12); None while it is not
        self._near_target_since: float | None = None
        self._near_zero_since: float | None = None
        self._velocity_bits = (False, False)
        self._mode = 0
        self._windows = (0, 0, 0, 0)
        self._max_velocity = float("inf")  # 0x607F, counts/s, read once per write
        self._ramps = (0, 0, 0)  # PROFILE_RAMPS, read once per write
        self.device_reset(application=True)

    # -- dictionary -----------------------------------------------------------------------------
    def device_reset(self, application: bool) -> None:
        if application:
            self.state = NOT_READY_TO_SWITCH_ON
            self._velocity_bits = (False, False)
            self._near_target_since = self._near_zero_since = None
            self._controlword = 0
            self.velocity_demand = 0.0
            self._store_i8(0x6061, 0)
            self._store(0x603F, 0, b"\0\0")
            self._store(0x1001, 0, b"\0")
            self._store(0x6075, 0, U32.pack(self._stored_rated_ma))
            self._store(0x6073, 0, struct.pack("<H", self._stored_max_permille))
            self._update_current_limit()
            self._mode = self.mode  # the dictionary's values again, read once
            self._load_velocity_windows()
            self._load_max_velocity()
            self._load_ramps()
            self._set_state(SWITCH_ON_DISABLED)  # transition 1, automatic
        self._publish(*self._measure(0.0, powered=False))

    def check_device_value(self, index: int, subindex: int, data: bytes) -> None:
        """CiA 402: a mode the drive does not run, or a quick-stop option code CiA 402 does not
        define, is refused (value range, 0x06090030). This emulator runs profile velocity."""
        value = int.from_bytes(data, "little", signed=True)
        if (index == 0x6060 and value not in SUPPORTED_MODES) or (
            index == 0x605A and value not in QUICK_STOP_OPTIONS
        ):
            raise SdoAbortedError(VALUE_RANGE)

    def on_object_written(self, index: int, subindex: int, data: bytes) -> None:
        if index == 0x6040:
            word = int.from_bytes(data, "little")
            new = cia402.next_state(self.state, word, self._controlword, self._quick_stop_option)
            if new is QUICK_STOP_ACTIVE and self.state is not new:
                new = self._quick_stop_state()
            if self.state is FAULT and new is not FAULT:
                self.clear_errors()
                self._store(0x603F, 0, b"\0\0")
                self.clear_heartbeat_loss()
            self._controlword = word
            self._set_state(new)
        elif index == 0x6060:
            self._store(0x6061, 0, bytes(data))
            self._mode = self.mode
        elif index in VELOCITY_WINDOW_OBJECTS:
            self._load_velocity_windows()
        elif index == MAX_PROFILE_VELOCITY:
            self._load_max_velocity()
        elif index in PROFILE_RAMPS:
            self._load_ramps()
        else:
            self._update_current_limit()

    def _load_velocity_windows(self) -> None:
        """0x606D-0x6070 as numbers, read once per write rather than every cycle."""
        self._windows = tuple(self._u16(index, 0) for index in VELOCITY_WINDOW_OBJECTS)

    def _load_ramps(self) -> None:
        self._ramps = tuple(self._u32(index, 0) for index in PROFILE_RAMPS)

    def _load_max_velocity(self) -> None:
        if self._has(MAX_PROFILE_VELOCITY, 0):
            self._max_velocity = float(self._u32(MAX_PROFILE_VELOCITY, 0))

    def _quick_stop_state(self) -> State:
        """Where a quick stop goes (transition 11, or 12 at once): with option code 0 the drive
        function is disabled, the motor free without a ramp; otherwise Quick stop active."""
        if self._quick_stop_option == QUICK_STOP_DISABLE_DRIVE:
            self.velocity_demand = 0.0
            return SWITCH_ON_DISABLED
        return QUICK_STOP_ACTIVE

    def _update_current_limit(self) -> None:
        """CiA 402: 0x6073 is the largest current, per mille of the rated current 0x6075."""
        rated_ma = U32.unpack(self.raw(0x6075, 0))[0]
        permille = struct.unpack("<H", self.raw(0x6073, 0))[0]
        self.current_limit_a = rated_ma * permille * 1e-6

    @property
    def _quick_stop_option(self) -> int:
        return struct.unpack("<h", self.raw(0x605A, 0))[0]

    @property
    def mode(self) -> int:
        return struct.unpack("<b", self.raw(0x6060, 0))[0]

    # -- faults ---------------------------------------------------------------------------------
    def inject_fault(
        self,
        code: int = EMCY_OVERCURRENT,
        register: int = ERROR_REGISTER_CURRENT,
        info: bytes = b"",
    ) -> None:
        """A device fault (transition 13): EMCY, error code, fault reaction."""
        self._store(0x603F, 0, struct.pack("<H", code))
        self.emcy(code, register | ERROR_REGISTER_GENERIC, info)
        self._fault_reaction()

    def _fault_reaction(self) -> None:
        """Transition 13, then CiA 402 0x605E, the fault reaction option code: 0 disables the
        drive at once (the motor free: transition 14 straight away), 1 and 2 first stop the
        motor on the slow-down or the quick-stop ramp (here both on 0x6085)."""
        if self.state in (FAULT, FAULT_REACTION_ACTIVE):
            return
        self._set_state(FAULT_REACTION_ACTIVE)
        if self._has(0x605E, 0) and struct.unpack("<h", self.raw(0x605E, 0))[0] == 0:
            self.velocity_demand = 0.0
            self._set_state(FAULT)

    def on_heartbeat_lost(self, node_id: int) -> None:
        # the EMCY (0x8130) is already sent by the base class; the reaction is 0x6007's
        self._connection_lost(EMCY_HEARTBEAT_FAULT)

    def go_bus_off(self) -> None:
        super().go_bus_off()
        self._connection_lost(EMCY_BUS_OFF)

    def _connection_lost(self, code: int) -> None:
        """CiA 402 0x6007, the abort connection option code: what the drive does when it loses
        its master (a heartbeat it consumes, its own bus-off). 0: nothing; 1: fault (Elmo's
        default); 2: disable voltage (the motor free at once); 3: quick stop."""
        option = struct.unpack("<h", self.raw(0x6007, 0))[0]
        if option == ABORT_FAULT:
            self._store(0x603F, 0, struct.pack("<H", code))
            self._fault_reaction()
        elif option == ABORT_DISABLE_VOLTAGE and self.state in POWERED:
            self._set_state(SWITCH_ON_DISABLED)
        elif option == ABORT_QUICK_STOP and self.state is OPERATION_ENABLED:
            self._set_state(self._quick_stop_state())

    # -- motion ---------------------------------------------------------------------------------
    def device_step(self, t: float) -> None:
        dt = 0.0 if self._last_t is None else t - self._last_t
        self._last_t = t
        target = self._target_velocity()
        self.velocity_demand = self._ramp(self.velocity_demand, target, dt)
        powered = self.state in POWERED
        if self.state in STOPPING and self.velocity_demand == 0.0:
            if self.state is FAULT_REACTION_ACTIVE:
                self._set_state(FAULT)  # transition 14
            elif self._quick_stop_option in (0, 1, 2, 3):
                self._set_state(SWITCH_ON_DISABLED)  # transition 12
            powered = self.state in POWERED
        if not powered:
            self.velocity_demand = 0.0
        x, v, current = self._measure(dt, powered)
        self._update_velocity_bits(t, self._publish(x, v, current), target)

    def _update_velocity_bits(self, t: float, actual: int, target: float) -> None:
        """CiA 402 profile velocity mode, statusword bit 10 (target reached: the actual
        velocity within 0x606D of the target for 0x606E ms) and bit 12 (speed: within 0x606F
        of zero for 0x6070 ms). Outside Operation enabled in this mode both read 0."""
        if self.state is OPERATION_ENABLED and self._mode == cia402.PROFILE_VELOCITY_MODE:
            window, window_ms, threshold, threshold_ms = self._windows
            self._near_target_since, target_reached = _held_since(
                self._near_target_since, t, abs(actual - target) <= window, window_ms
            )
            self._near_zero_since, speed_zero = _held_since(
                self._near_zero_since, t, abs(actual) <= threshold, threshold_ms
            )
            bits = (target_reached, speed_zero)
        else:
            self._near_target_since = self._near_zero_since = None
            bits = (False, False)
        if bits != self._velocity_bits:
            self._velocity_bits = bits
            self._store_statusword()

    def _target_velocity(self) -> float:
        if self.state is OPERATION_ENABLED and self._mode == cia402.PROFILE_VELOCITY_MODE:
            target = float(I32.unpack(self.raw(0x60FF, 0))[0])
            limit = self._max_velocity
            return target if -limit <= target <= limit else (limit if target > 0 else -limit)
        return 0.0  # quick stop, fault reaction, or not enabled: stop

    def _ramp(self, current: float, target: float, dt: float) -> float:
        acceleration, deceleration, quick_stop = self._ramps
        if self.state in STOPPING:
            rate = quick_stop
        elif abs(target) > abs(current) and target * current >= 0:
            rate = acceleration
        else:
            rate = deceleration
        step = rate * dt
        if abs(target - current) <= step:
            return target
        return current + step if target > current else current - step

    def _measure(self, dt: float, powered: bool) -> tuple[float, float, float]:
        speed_mm_s = self.scaling.mm(self.velocity_demand)
        return self.port.drive_step(self.t, dt, speed_mm_s, powered, self.current_limit_a)

    def _publish(self, x_mm: float, v_mm_s: float, current_a: float) -> int:
        """The measured motion into 0x6064 and 0x606C; returns the velocity in counts."""
        s = self.scaling
        self.current_a = current_a
        velocity = s.counts(v_mm_s)
        self._store(0x6064, 0, I32.pack(s.counts(x_mm)))
        self._store(0x606C, 0, I32.pack(velocity))
        return velocity

    def _set_state(self, state: State) -> None:
        self.state = state
        self._store_statusword()

    def _store_statusword(self) -> None:
        target_reached, speed_zero = self._velocity_bits
        word = cia402.statusword(self.state, target_reached=target_reached, speed_zero=speed_zero)
        self._store(0x6041, 0, struct.pack("<H", word))

    def _store_i8(self, index: int, value: int) -> None:
        self._store(index, 0, struct.pack("<b", value))

    @property
    def statusword(self) -> int:
        return struct.unpack("<H", self.raw(0x6041, 0))[0]


def _held_since(
    since: float | None, t: float, holds: bool, time_ms: int
) -> tuple[float | None, bool]:
    """A condition's start (kept while it holds, None while it does not) and whether it has
    held for ``time_ms`` by ``t``."""
    if not holds:
        return None, False
    if since is None:
        since = t
    return since, 1000.0 * (t - since) >= time_ms - 1e-9

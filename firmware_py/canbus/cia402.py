"""CiA 402 (drives and motion control) state machine: statusword, controlword, transitions.

Shared by the controller's master, which decodes statuswords and issues commands, and by the
drive emulator, which implements the transitions. Pure functions and constants only.
"""

from __future__ import annotations

import enum
import functools

PROFILE_VELOCITY_MODE = 3  # 0x6060


class State(enum.Enum):
    NOT_READY_TO_SWITCH_ON = "Not ready to switch on"
    SWITCH_ON_DISABLED = "Switch on disabled"
    READY_TO_SWITCH_ON = "Ready to switch on"
    SWITCHED_ON = "Switched on"
    OPERATION_ENABLED = "Operation enabled"
    QUICK_STOP_ACTIVE = "Quick stop active"
    FAULT_REACTION_ACTIVE = "Fault reaction active"
    FAULT = "Fault"


# The states as module constants too, read on every SYNC: on CPython 3.11 a member read from
# its class (``State.FAULT``) goes through the hook of ``EnumType.__getattr__``, 65 ns where a
# module constant takes 2 (see ``firmware_py.core.supervisor``)
NOT_READY_TO_SWITCH_ON = State.NOT_READY_TO_SWITCH_ON
SWITCH_ON_DISABLED = State.SWITCH_ON_DISABLED
READY_TO_SWITCH_ON = State.READY_TO_SWITCH_ON
SWITCHED_ON = State.SWITCHED_ON
OPERATION_ENABLED = State.OPERATION_ENABLED
QUICK_STOP_ACTIVE = State.QUICK_STOP_ACTIVE
FAULT_REACTION_ACTIVE = State.FAULT_REACTION_ACTIVE
FAULT = State.FAULT


# Statusword bits 0-3, 5, 6 for each state: (mask, value). CiA 402-2 table "statusword".
_STATUS_PATTERNS = (
    (0x4F, 0x00, State.NOT_READY_TO_SWITCH_ON),
    (0x4F, 0x40, State.SWITCH_ON_DISABLED),
    (0x6F, 0x21, State.READY_TO_SWITCH_ON),
    (0x6F, 0x23, State.SWITCHED_ON),
    (0x6F, 0x27, State.OPERATION_ENABLED),
    (0x6F, 0x07, State.QUICK_STOP_ACTIVE),
    (0x4F, 0x0F, State.FAULT_REACTION_ACTIVE),
    (0x4F, 0x08, State.FAULT),
)
_STATUS_BITS = {
    State.NOT_READY_TO_SWITCH_ON: 0x0000,
    State.SWITCH_ON_DISABLED: 0x0040,
    State.READY_TO_SWITCH_ON: 0x0021,
    State.SWITCHED_ON: 0x0023,
    State.OPERATION_ENABLED: 0x0027,
    State.QUICK_STOP_ACTIVE: 0x0007,
    State.FAULT_REACTION_ACTIVE: 0x000F,
    State.FAULT: 0x0008,
}
SW_VOLTAGE_ENABLED = 1 << 4
SW_WARNING = 1 << 7
SW_REMOTE = 1 << 9
SW_TARGET_REACHED = 1 << 10
SW_INTERNAL_LIMIT = 1 << 11
SW_SPEED_ZERO = 1 << 12  # profile velocity mode: 1 = speed is (within 0x606F) zero


class Command(enum.IntEnum):
    """Controlword values of the device control commands (bits 0-3 and 7)."""

    SHUTDOWN = 0x0006
    SWITCH_ON = 0x0007
    ENABLE_OPERATION = 0x000F
    DISABLE_VOLTAGE = 0x0000
    QUICK_STOP = 0x0002
    DISABLE_OPERATION = 0x0007
    FAULT_RESET = 0x0080


CW_FAULT_RESET = 0x0080


@functools.cache  # pure, a handful of distinct words, and read on every SYNC of each drive
def decode_statusword(statusword: int) -> State:
    for mask, value, state in _STATUS_PATTERNS:
        if statusword & mask == value:
            return state
    raise ValueError(f"statusword 0x{statusword:04X} matches no CiA 402 state")


def statusword(
    state: State,
    voltage: bool = True,
    remote: bool = True,
    target_reached: bool = False,
    internal_limit: bool = False,
    speed_zero: bool = False,
) -> int:
    word = _STATUS_BITS[state]
    if state in (State.READY_TO_SWITCH_ON, State.SWITCHED_ON, State.OPERATION_ENABLED):
        word |= 1 << 5  # quick stop bit: 1 = not in quick stop
    if voltage:
        word |= SW_VOLTAGE_ENABLED
    if remote:
        word |= SW_REMOTE
    if target_reached:
        word |= SW_TARGET_REACHED
    if internal_limit:
        word |= SW_INTERNAL_LIMIT
    if speed_zero:
        word |= SW_SPEED_ZERO
    return word


def _is(cw: int, mask: int, value: int) -> bool:
    return cw & mask == value


def next_state(
    state: State, controlword: int, previous_controlword: int, quick_stop_option: int = 2
) -> State:
    """The state after a controlword, by the transitions of CiA 402-2 (numbers in comments).

    Transitions 13 and 14 (fault) come from the drive, not from the controlword; a quick stop's
    end (12 by option code 0-3) is driven by the drive's own deceleration.
    """
    shutdown = _is(controlword, 0x87, 0x06)
    switch_on = _is(controlword, 0x8F, 0x07)
    enable = _is(controlword, 0x8F, 0x0F)
    disable_voltage = _is(controlword, 0x82, 0x00)
    quick_stop = _is(controlword, 0x86, 0x02)
    fault_reset = bool(controlword & CW_FAULT_RESET) and not (previous_controlword & CW_FAULT_RESET)
    s = State
    if state is s.FAULT:
        return s.SWITCH_ON_DISABLED if fault_reset else state  # 15
    if state in (s.NOT_READY_TO_SWITCH_ON, s.FAULT_REACTION_ACTIVE):
        return state
    if state is s.SWITCH_ON_DISABLED:
        return s.READY_TO_SWITCH_ON if shutdown else state  # 2
    if state is s.READY_TO_SWITCH_ON:
        if disable_voltage or quick_stop:
            return s.SWITCH_ON_DISABLED  # 7
        if switch_on:
            return s.SWITCHED_ON  # 3
        if enable:
            return s.OPERATION_ENABLED  # 3 + 4 (allowed by CiA 402 for 0x0F)
        return state
    if state is s.SWITCHED_ON:
        if disable_voltage or quick_stop:
            return s.SWITCH_ON_DISABLED  # 10
        if shutdown:
            return s.READY_TO_SWITCH_ON  # 6
        if enable:
            return s.OPERATION_ENABLED  # 4
        return state
    if state is s.OPERATION_ENABLED:
        if disable_voltage:
            return s.SWITCH_ON_DISABLED  # 9
        if quick_stop:
            return s.QUICK_STOP_ACTIVE  # 11
        if shutdown:
            return s.READY_TO_SWITCH_ON  # 8
        if switch_on:
            return s.SWITCHED_ON  # 5
        return state
    if state is s.QUICK_STOP_ACTIVE:
        if disable_voltage:
            return s.SWITCH_ON_DISABLED  # 12
        if enable and quick_stop_option in (5, 6, 7, 8):
            return s.OPERATION_ENABLED  # 16
        return state
    raise AssertionError(state)


def drive_is_powered(state: State) -> bool:
    """Whether the motor is under control (torque applied) in this state."""
    return state in (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE)

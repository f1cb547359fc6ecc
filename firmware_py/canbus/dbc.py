"""The DBC of the bus, generated from the plan with cantools: PDOs, SYNC, NMT, heartbeats, EMCY.

``dbc/exo.dbc`` is this module's output, committed so that any capture can be decoded without
the project installed (``cantools decode dbc/exo.dbc < candump.log``); ``exo dbc --check``
regenerates it and fails when the committed file is stale.
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path

import cantools
from cantools.database.can import Database, Message, Node, Signal
from cantools.database.conversion import BaseConversion

from firmware_py.canbus import plan
from firmware_py.core.supervisor import Mode

NMT_STATES = OrderedDict(
    [(0, "BOOTUP"), (4, "STOPPED"), (5, "OPERATIONAL"), (127, "PRE_OPERATIONAL")]
)
NMT_COMMANDS = OrderedDict(
    [
        (1, "START"),
        (2, "STOP"),
        (128, "ENTER_PRE_OPERATIONAL"),
        (129, "RESET_NODE"),
        (130, "RESET_COMMUNICATION"),
    ]
)
_SIGNED = {"i8", "i16", "i32"}


def _signal(
    name: str,
    start_byte: int,
    dtype: str,
    scale: float = 1.0,
    unit: str = "",
    receivers: list[str] | None = None,
    choices: OrderedDict | None = None,
    bits: int | None = None,
    start_bit: int | None = None,
    comment: str = "",
) -> Signal:
    length = bits if bits is not None else 8 * plan.TYPE_SIZES[dtype]
    return Signal(
        name=name,
        start=start_bit if start_bit is not None else 8 * start_byte,
        length=length,
        byte_order="little_endian",
        is_signed=dtype in _SIGNED,
        conversion=BaseConversion.factory(scale=scale, offset=0, choices=choices),
        unit=unit or None,
        receivers=receivers or [],
        comment=comment or None,
    )


def _pdo_message(pdo: plan.Pdo) -> Message:
    signals = []
    for f, offset in pdo.layout():
        receivers = [f.consumer] if f.consumer else list(pdo.consumers)
        comment = f"0x{f.index:04X}:{f.subindex}"
        if f.signal.startswith("state_"):
            side = f.signal.removeprefix("state_")
            signals += [
                _signal(
                    f"mode_{side}",
                    offset,
                    "u8",
                    bits=4,
                    start_bit=8 * offset,
                    receivers=receivers,
                    choices=OrderedDict((i, m.name) for i, m in enumerate(Mode)),
                    comment="leg supervisor mode",
                ),
            ]
            signals += [
                _signal(
                    f"{name}_{side}",
                    offset,
                    "u8",
                    bits=1,
                    start_bit=8 * offset + bit.bit_length() - 1,
                    receivers=receivers,
                    comment=flag_comment,
                )
                for bit, name, flag_comment in plan.STATE_FLAGS
            ]
            continue
        signals.append(
            _signal(f.signal, offset, f.dtype, f.scale, f.unit, receivers, comment=comment)
        )
    cycle = round(pdo.every_n_sync * 1000 / plan.CONTROL_RATE_HZ) if pdo.trigger == "sync" else None
    return Message(
        frame_id=pdo.cob_id,
        name=pdo.name,
        length=pdo.length,
        signals=signals,
        senders=[pdo.producer],
        cycle_time=cycle,
        comment=f"{pdo.trigger} PDO of {pdo.producer}"
        + (
            f", every {pdo.every_n_sync} SYNC"
            if pdo.trigger == "sync"
            else f", inhibit {pdo.inhibit_ms:g} ms"
        ),
    )


def build_database() -> Database:
    messages = [
        Message(
            frame_id=plan.SYNC_COB_ID,
            name="SYNC",
            length=0,
            signals=[],
            senders=["controller"],
            cycle_time=1,
            comment="CiA 301 SYNC, 1 kHz",
        ),
        Message(
            frame_id=plan.NMT_COB_ID,
            name="NMT",
            length=2,
            senders=["controller"],
            signals=[
                _signal("nmt_command", 0, "u8", choices=NMT_COMMANDS),
                _signal("nmt_node_id", 1, "u8", comment="0: all nodes"),
            ],
            comment="CiA 301 NMT node control",
        ),
    ]
    messages += [_pdo_message(p) for p in plan.PDOS]
    for n in plan.NODES:
        messages.append(
            Message(
                frame_id=0x700 + n.node_id,
                name=f"HEARTBEAT_{n.name.upper()}",
                length=1,
                senders=[n.name],
                cycle_time=plan.heartbeat_ms(n),
                signals=[_signal(f"nmt_state_{n.name}", 0, "u8", choices=NMT_STATES)],
            )
        )
    for n in plan.SLAVES:
        messages.append(
            Message(
                frame_id=0x080 + n.node_id,
                name=f"EMCY_{n.name.upper()}",
                length=8,
                senders=[n.name],
                signals=[
                    _signal(f"emcy_code_{n.name}", 0, "u16", comment="CiA 301 error code"),
                    _signal(f"emcy_register_{n.name}", 2, "u8", comment="0x1001"),
                    _signal(
                        f"emcy_data_{n.name}", 3, "u8", bits=40, comment="manufacturer-specific"
                    ),
                ],
            )
        )
    nodes = [Node(n.name) for n in plan.NODES]
    return Database(messages=messages, nodes=nodes, version="exo-shank bus plan")


def render() -> str:
    """The DBC text, with Unix line ends (cantools writes CRLF) so that diffs stay readable."""
    return build_database().as_dbc_string().replace("\r\n", "\n")


def default_path() -> Path:
    return Path(__file__).resolve().parents[2] / "dbc" / "exo.dbc"


def load(path: Path | None = None) -> Database:
    return cantools.database.load_file(str(path or default_path()))

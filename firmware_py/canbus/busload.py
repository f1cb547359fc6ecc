"""Worst-case bus load of the plan, bit stuffing included.

A classic CAN data frame with an 11-bit identifier and ``n`` data bytes is at most::

    47 + 8 n + floor((34 + 8 n - 1) / 4)  bits

(Davis, Burns, Bril, Lukkien, "Controller Area Network (CAN) schedulability analysis: refuted,
revisited and revised", Real-Time Systems 35, 2007): 34 bits of SOF, identifier, control field
and CRC plus the data are exposed to stuffing (one stuff bit per four after the first), 13 are
not (CRC delimiter, ACK, end of frame, interframe space). Event-driven frames count at the rate
their inhibit time allows, the worst they can do.
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_py.canbus import plan

DEFAULT_BITRATE = 1_000_000
#: the plan's budget at 1 Mbit/s, worst case: 60 % for the 1 kHz loop and its sensors (the
#: choices plan.py names), and the 5 ms heartbeats of the drives and the controller that
#: stop a lost drive or a dead controller within 20 ms (issue 12) take 3.9 % more
LOAD_LIMIT_PERCENT = 65.0


def worst_case_bits(data_bytes: int) -> int:
    if not 0 <= data_bytes <= 8:
        raise ValueError(f"a classic CAN frame carries 0-8 data bytes, not {data_bytes}")
    return 47 + 8 * data_bytes + (34 + 8 * data_bytes - 1) // 4


@dataclass(frozen=True, slots=True)
class FrameLoad:
    name: str
    cob_id: int
    data_bytes: int
    frames_per_s: float
    note: str

    @property
    def bits(self) -> int:
        return worst_case_bits(self.data_bytes)

    @property
    def bits_per_s(self) -> float:
        return self.bits * self.frames_per_s


def frame_table() -> list[FrameLoad]:
    """Every frame the bus carries in the operational state, at its worst-case rate."""
    rows = [FrameLoad("SYNC", plan.SYNC_COB_ID, 0, plan.CONTROL_RATE_HZ, "every 1 ms")]
    for p in plan.PDOS:
        note = (
            f"every {p.every_n_sync} SYNC"
            if p.trigger == "sync"
            else f"event, inhibit {p.inhibit_ms:g} ms"
        )
        rows.append(FrameLoad(p.name, p.cob_id, p.length, p.frames_per_second(), note))
    for n in plan.NODES:
        rows.append(
            FrameLoad(
                f"HEARTBEAT {n.name}",
                0x700 + n.node_id,
                1,
                1000.0 / plan.heartbeat_ms(n),
                f"every {plan.heartbeat_ms(n)} ms",
            )
        )
    for n in plan.SLAVES:
        rows.append(
            FrameLoad(
                f"EMCY {n.name}",
                0x080 + n.node_id,
                8,
                1000.0 / plan.EMCY_INHIBIT_MS,
                f"event, inhibit {plan.EMCY_INHIBIT_MS} ms",
            )
        )
    return rows


def report(bitrate: int = DEFAULT_BITRATE) -> dict:
    rows = frame_table()
    total = sum(r.bits_per_s for r in rows)
    return {
        "bitrate": bitrate,
        "frames": [
            {
                "name": r.name,
                "cob_id": f"0x{r.cob_id:03X}",
                "data_bytes": r.data_bytes,
                "bits_worst": r.bits,
                "frames_per_s": r.frames_per_s,
                "load_percent": 100.0 * r.bits_per_s / bitrate,
                "note": r.note,
            }
            for r in rows
        ],
        "bits_per_s_worst": total,
        "load_percent_worst": 100.0 * total / bitrate,
        "limit_percent": LOAD_LIMIT_PERCENT,
        "excluded": "SDO and NMT traffic: boot and fault handling only, not in operation",
    }


def format_table(rep: dict) -> str:
    lines = [
        f"{'frame':26s} {'COB-ID':>6s} {'bytes':>5s} {'bits':>4s} {'frames/s':>8s} "
        f"{'load %':>7s}  trigger"
    ]
    for f in rep["frames"]:
        lines.append(
            f"{f['name']:26s} {f['cob_id']:>6s} {f['data_bytes']:5d} "
            f"{f['bits_worst']:4d} {f['frames_per_s']:8.1f} {f['load_percent']:7.2f}"
            f"  {f['note']}"
        )
    lines.append(
        f"{'total (worst case)':26s} {'':>6s} {'':>5s} {'':>4s} {'':>8s} "
        f"{rep['load_percent_worst']:7.2f}  at {rep['bitrate'] / 1e6:g} Mbit/s, "
        f"limit {rep['limit_percent']:g} %"
    )
    lines.append(f"not counted: {rep['excluded']}")
    return "\n".join(lines)

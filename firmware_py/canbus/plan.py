"""The bus plan: every node, COB-ID and PDO layout of the exoskeleton's CAN bus, defined once.

The controller's master, the HIL's node emulators, the DBC generator, the bus-load table and the
Rerun listener all read this module; nothing else hard-codes a COB-ID or a byte offset.

**The 60 % budget.** At 1 Mbit/s a millisecond holds 1000 bits, and a classic 8-byte frame costs
up to 135 of them with worst-case bit stuffing. Control at 1 kHz needs, every millisecond, the
SYNC, a speed command for each drive, each drive's position and state, and both cable forces:
as one frame per drive and per load cell that is already 66 % before IMUs, heartbeats or
telemetry. So the plan shares frames where CANopen allows it:

* one **command RPDO** carries both drives' target velocities (0x60FF); each drive maps its own
  half and skips the other with dummy entries (the Gold supports the UNSIGNED8 dummy, index
  0x0005, per ``[DummyUsage]`` of its EDS);
* one **two-channel load-cell amplifier** node sends both forces in one TPDO (CiA 404 analog
  inputs, 0x7130);
* the **controlword** travels in its own event-driven RPDO, sent only when the master changes
  it (with an inhibit time), not every millisecond;
* each drive's 1 kHz TPDO holds its position actual (0x6064) and statusword (0x6041). Its
  velocity actual (0x606C) would need a second 1 kHz frame per drive (4 + 4 + 2 bytes do not fit
  in 8), which the budget cannot carry; the master differentiates the 1 kHz encoder position,
  as the drive's own velocity estimate does, and reads 0x606C by SDO at boot.

``firmware_py.canbus.busload`` computes the worst case from this plan (``exo bus-load``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

CONTROL_RATE_HZ = 1000
IMU_RATE_HZ = 100  # the IMUs' own clock: their TPDOs are event-driven, one per sample
IMU_INHIBIT_MS = 5  # bounds an IMU node's TPDO rate at twice its sample rate
TELEMETRY_SYNC_DIVIDER = 10  # the controller's telemetry on every 10th SYNC: 100 Hz
HEARTBEAT_MS = 100  # the sensor nodes' heartbeat (their data has its own deadlines)
#: The drives and the controller watch each other's heartbeat, and a drive that has lost its
#: controller (or the controller a drive) must be stopped within 20 ms (issue 12): both
#: produce every 5 ms and each consumer allows two periods, so a silence is caught 5-10 ms
#: after the last heartbeat (CiA 301 leaves the times to the system; Elmo takes 1 ms steps)
FAST_HEARTBEAT_MS = 5
FAST_CONSUMER_MS = 2 * FAST_HEARTBEAT_MS
SENSOR_CONSUMER_MS = 3 * HEARTBEAT_MS
EMCY_INHIBIT_MS = 100
CONTROLWORD_INHIBIT_MS = 10
PROFILE_MIN_INTERVAL_MS = 200  # at most one profile update per leg per 0.2 s (a stride)

#: Sign of each leg's IMU pitch relative to the segment angles: the sensors sit on the lateral
#: side of each leg, so the right leg's face the other way. Part of the installation, like the
#: node IDs: the controller's calibration uses it, the HIL emulates it.
IMU_MOUNTING_SIGN = {"left": 1.0, "right": -1.0}

SYNC_COB_ID = 0x080
NMT_COB_ID = 0x000
TYPE_SIZES = {"i8": 1, "u8": 1, "i16": 2, "u16": 2, "i32": 4, "u32": 4}
#: CANopen data type codes, as in EDS files.
TYPE_CODES = {
    "i8": 0x0002,
    "i16": 0x0003,
    "i32": 0x0004,
    "u8": 0x0005,
    "u16": 0x0006,
    "u32": 0x0007,
}
DUMMY_U8 = (0x0005, 0x00)  # a mapped dummy entry: one byte to skip


@dataclass(frozen=True, slots=True)
class Node:
    name: str
    node_id: int
    kind: str  # controller, drive, imu, loadcell
    side: str | None = None  # left, right, or None for shared nodes
    vendor_id: int = 0
    product_code: int = 0
    revision: int = 0
    eds: str | None = None  # file name under firmware_py/eds


@dataclass(frozen=True, slots=True)
class Field:
    """One mapped object of a PDO, with its physical meaning for the DBC and the decoders."""

    signal: str  # DBC signal name
    index: int
    subindex: int
    dtype: str  # key of TYPE_SIZES
    scale: float = 1.0  # physical = raw * scale
    unit: str = ""
    consumer: str | None = None  # for shared RPDOs: the node that maps this field

    @property
    def size(self) -> int:
        return TYPE_SIZES[self.dtype]


@dataclass(frozen=True, slots=True)
class Pdo:
    """A PDO on the bus: who sends it, who maps it, when, and its fields in byte order."""

    name: str
    cob_id: int
    producer: str
    consumers: tuple[str, ...]
    fields: tuple[Field, ...]
    trigger: str  # "sync": every n-th SYNC; "event": on change, bounded by inhibit_ms
    every_n_sync: int = 1
    inhibit_ms: float = 0.0
    pdo_number: dict[str, int] = field(default_factory=dict)  # node -> 1-based TPDO/RPDO number
    #: an event-driven PDO whose events come at a known rate (an IMU's samples): its frames per
    #: second for the bus load; None: the most its inhibit time allows
    event_rate_hz: float | None = None

    @property
    def length(self) -> int:
        return sum(f.size for f in self.fields)

    @property
    def transmission_type(self) -> int:
        """CiA 301 transmission type: n = synchronous every n-th SYNC, 255 = event-driven."""
        return self.every_n_sync if self.trigger == "sync" else 255

    def frames_per_second(self) -> float:
        if self.trigger == "sync":
            return CONTROL_RATE_HZ / self.every_n_sync
        if self.event_rate_hz is not None:
            return self.event_rate_hz
        return 1000.0 / self.inhibit_ms

    def layout(self) -> list[tuple[Field, int]]:
        """(field, byte offset) pairs."""
        out, offset = [], 0
        for f in self.fields:
            out.append((f, offset))
            offset += f.size
        return out

    def mapping_for(self, node: str) -> list[tuple[int, int, int]]:
        """The (index, subindex, bits) mapping entries ``node`` writes for this PDO: its own
        fields, and UNSIGNED8 dummies over the bytes that belong to another consumer."""
        entries = []
        for f in self.fields:
            if f.consumer is None or f.consumer == node:
                entries.append((f.index, f.subindex, 8 * f.size))
            else:
                entries += [(DUMMY_U8[0], DUMMY_U8[1], 8)] * f.size
        return entries


ELMO_VENDOR_ID = 0x0000009A
ELMO_GOLD_PRODUCT = 0x00030923
PROJECT_VENDOR_ID = 0x00000EA5  # placeholder vendor ID of this project's own sensor nodes

#: the plan's nodes with their default IDs; ``use_node_ids`` applies an installation's own
DEFAULT_NODES: tuple[Node, ...] = (
    Node("controller", 0x01, "controller"),
    Node(
        "drive_left",
        0x0A,
        "drive",
        "left",
        ELMO_VENDOR_ID,
        ELMO_GOLD_PRODUCT,
        0x000103F6,
        "exo_drive.eds",
    ),
    Node(
        "drive_right",
        0x0B,
        "drive",
        "right",
        ELMO_VENDOR_ID,
        ELMO_GOLD_PRODUCT,
        0x000103F6,
        "exo_drive.eds",
    ),
    Node("imu_left", 0x14, "imu", "left", PROJECT_VENDOR_ID, 0x00000101, 1, "exo_imu.eds"),
    Node("imu_right", 0x15, "imu", "right", PROJECT_VENDOR_ID, 0x00000101, 1, "exo_imu.eds"),
    Node("loadcell", 0x1E, "loadcell", None, PROJECT_VENDOR_ID, 0x00000201, 1, "exo_loadcell.eds"),
)
# The installed plan (set by ``_install``, below): every module reads these at call time.
NODES: tuple[Node, ...] = DEFAULT_NODES
CONTROLLER: Node = DEFAULT_NODES[0]
NODE_BY_NAME: dict[str, Node] = {}
NODE_BY_ID: dict[int, Node] = {}
SLAVES: tuple[Node, ...] = ()


def node(name: str) -> Node:
    return NODE_BY_NAME[name]


def heartbeat_ms(n: Node) -> int:
    """The node's heartbeat producer time (0x1017)."""
    return FAST_HEARTBEAT_MS if n.kind in ("controller", "drive") else HEARTBEAT_MS


def heartbeat_consumer_ms(n: Node) -> int:
    """How long a consumer of the node's heartbeat waits before it declares it lost."""
    return FAST_CONSUMER_MS if n.kind in ("controller", "drive") else SENSOR_CONSUMER_MS


def drive(side: str) -> Node:
    return NODE_BY_NAME[f"drive_{side}"]


def imu(side: str) -> Node:
    return NODE_BY_NAME[f"imu_{side}"]


# Scalings on the wire. Drive units are encoder counts (Elmo's default user units).
IMU_ANGLE_SCALE = 0.01  # deg per bit, +-327 deg
IMU_RATE_SCALE = 0.1  # deg/s per bit, +-3276 deg/s
FORCE_SCALE = 0.1  # N per bit, +-3276 N
TELEMETRY_FORCE_SCALE = 0.1  # N
TELEMETRY_SPEED_SCALE = 0.1  # mm/s, +-3276 mm/s
# The TELEMETRY state byte: the supervisor mode in bits 0-3, then one bit per flag.
STATE_MODE_MASK = 0x0F
STATE_STANCE = 0x10
STATE_FOOT_CONTACT = 0x20  # a FootContact since the last frame
STATE_FOOT_OFF = 0x40  # a FootOff since the last frame
STATE_FLAGS = (  # (bit, DBC signal prefix, comment)
    (STATE_STANCE, "stance", "gait phase: 1 stance, 0 swing"),
    (STATE_FOOT_CONTACT, "foot_contact", "FootContact since the last frame"),
    (STATE_FOOT_OFF, "foot_off", "FootOff since the last frame"),
)
PROFILE_ANGLE_SCALE = 0.01  # deg


def _imu_fields(side: str) -> tuple[Field, ...]:
    return (
        Field(f"shank_angle_{side}", 0x2100, 1, "i16", IMU_ANGLE_SCALE, "deg"),
        Field(f"shank_rate_{side}", 0x2100, 2, "i16", IMU_RATE_SCALE, "deg/s"),
        Field(f"foot_pitch_{side}", 0x2101, 1, "i16", IMU_ANGLE_SCALE, "deg"),
        Field(f"foot_rate_{side}", 0x2101, 2, "i16", IMU_RATE_SCALE, "deg/s"),
    )


def _telemetry_fields(side: str) -> tuple[Field, ...]:
    return (
        Field(f"f_des_{side}", 0x2300, 1, "i16", TELEMETRY_FORCE_SCALE, "N"),
        Field(f"v_fb_{side}", 0x2300, 2, "i16", TELEMETRY_SPEED_SCALE, "mm/s"),
        Field(f"v_ff_{side}", 0x2300, 3, "i16", TELEMETRY_SPEED_SCALE, "mm/s"),
        Field(f"state_{side}", 0x2300, 4, "u8"),  # STATE_MODE_MASK and STATE_FLAGS
        Field(f"stride_{side}", 0x2300, 5, "u8"),
    )


def _profile_fields(side: str) -> tuple[Field, ...]:
    return (
        Field(f"mu_{side}", 0x2301, 1, "i16", PROFILE_ANGLE_SCALE, "deg"),
        Field(f"sigma1_{side}", 0x2301, 2, "u16", PROFILE_ANGLE_SCALE, "deg"),
        Field(f"sigma2_{side}", 0x2301, 3, "u16", PROFILE_ANGLE_SCALE, "deg"),
        Field(f"update_accepted_{side}", 0x2301, 4, "u8"),
        Field(f"profile_stride_{side}", 0x2301, 5, "u8"),
    )


def _pdos() -> tuple[Pdo, ...]:
    """Every PDO of the plan, its COB-IDs from the installed node IDs (CiA 301's predefined
    connection set: 0x180/0x280/0x380/0x480 + the producer's ID for TPDOs 1-4, 0x200/0x300 +
    the consumer's for RPDOs 1-2)."""
    return (
        Pdo(
            "DRIVE_CMD",
            0x180 + node("controller").node_id,
            "controller",
            ("drive_left", "drive_right"),
            (
                Field("target_velocity_left", 0x60FF, 0, "i32", 1.0, "counts/s", "drive_left"),
                Field("target_velocity_right", 0x60FF, 0, "i32", 1.0, "counts/s", "drive_right"),
            ),
            "sync",
            pdo_number={"controller": 1, "drive_left": 1, "drive_right": 1},
        ),
        *(
            Pdo(
                f"DRIVE_FB_{s.upper()}",
                0x180 + drive(s).node_id,
                drive(s).name,
                ("controller",),
                (
                    Field(f"position_actual_{s}", 0x6064, 0, "i32", 1.0, "counts"),
                    Field(f"statusword_{s}", 0x6041, 0, "u16"),
                ),
                "sync",
                pdo_number={drive(s).name: 1},
            )
            for s in ("left", "right")
        ),
        Pdo(
            "LOADCELL",
            0x180 + node("loadcell").node_id,
            "loadcell",
            ("controller",),
            (
                Field("force_left", 0x7130, 1, "i16", FORCE_SCALE, "N"),
                Field("force_right", 0x7130, 2, "i16", FORCE_SCALE, "N"),
            ),
            "sync",
            pdo_number={"loadcell": 1},
        ),
        *(
            Pdo(
                f"IMU_{s.upper()}",
                0x180 + imu(s).node_id,
                imu(s).name,
                ("controller",),
                _imu_fields(s),
                "event",
                inhibit_ms=IMU_INHIBIT_MS,
                event_rate_hz=IMU_RATE_HZ,  # one frame a sample: jitter moves frames, adds none
                pdo_number={imu(s).name: 1},
            )
            for s in ("left", "right")
        ),
        *(
            Pdo(
                f"DRIVE_CTRL_{s.upper()}",
                0x300 + drive(s).node_id,
                "controller",
                (drive(s).name,),
                (Field(f"controlword_{s}", 0x6040, 0, "u16"),),
                "event",
                inhibit_ms=CONTROLWORD_INHIBIT_MS,
                pdo_number={drive(s).name: 2},
            )
            for s in ("left", "right")
        ),
        Pdo(
            "TELEMETRY_LEFT",
            0x280 + node("controller").node_id,
            "controller",
            (),
            _telemetry_fields("left"),
            "sync",
            every_n_sync=TELEMETRY_SYNC_DIVIDER,
            pdo_number={"controller": 2},
        ),
        Pdo(
            "TELEMETRY_RIGHT",
            0x380 + node("controller").node_id,
            "controller",
            (),
            _telemetry_fields("right"),
            "sync",
            every_n_sync=TELEMETRY_SYNC_DIVIDER,
            pdo_number={"controller": 3},
        ),
        Pdo(
            "PROFILE_LEFT",
            0x480 + node("controller").node_id,
            "controller",
            (),
            _profile_fields("left"),
            "event",
            inhibit_ms=PROFILE_MIN_INTERVAL_MS,
            pdo_number={"controller": 4},
        ),
        Pdo(
            "PROFILE_RIGHT",
            0x481 + node("controller").node_id,  # TPDO 5: past the predefined set, the next one
            "controller",
            (),
            _profile_fields("right"),
            "event",
            inhibit_ms=PROFILE_MIN_INTERVAL_MS,
            pdo_number={"controller": 5},
        ),
    )


PDOS: tuple[Pdo, ...] = ()
PDO_BY_NAME: dict[str, Pdo] = {}
PDO_BY_COB: dict[int, Pdo] = {}


def _install(node_ids: dict[str, int]) -> None:
    global NODES, CONTROLLER, NODE_BY_NAME, NODE_BY_ID, SLAVES, PDOS, PDO_BY_NAME, PDO_BY_COB
    NODES = tuple(
        dataclasses.replace(n, node_id=node_ids.get(n.name, n.node_id)) for n in DEFAULT_NODES
    )
    CONTROLLER = NODES[0]
    NODE_BY_NAME = {n.name: n for n in NODES}
    NODE_BY_ID = {n.node_id: n for n in NODES}
    SLAVES = tuple(n for n in NODES if n.kind != "controller")
    PDOS = _pdos()
    PDO_BY_NAME = {p.name: p for p in PDOS}
    PDO_BY_COB = {p.cob_id: p for p in PDOS}


def use_node_ids(node_ids: dict[str, int]) -> None:
    """Install the plan with these node IDs (by node name; the others keep their default).
    Called before anything opens the bus (``firmware_py.installation``): the master, the
    emulators, the codecs, the DBC and the decoders read the plan as installed."""
    unknown = node_ids.keys() - {n.name for n in DEFAULT_NODES}
    if unknown:
        raise ValueError(f"no such node in the plan: {', '.join(sorted(unknown))}")
    ids = [node_ids.get(n.name, n.node_id) for n in DEFAULT_NODES]
    if len(set(ids)) != len(ids) or not all(1 <= i <= 127 for i in ids):
        raise ValueError(f"node IDs must be unique, 1-127: {ids}")
    _install(node_ids)


def installed_node_ids() -> dict[str, int]:
    """The node IDs that differ from the plan's defaults (what ``use_node_ids`` was given)."""
    return {
        n.name: n.node_id
        for n, d in zip(NODES, DEFAULT_NODES, strict=True)
        if n.node_id != d.node_id
    }


def tpdos_of(node_name: str) -> list[Pdo]:
    return sorted(
        (p for p in PDOS if p.producer == node_name), key=lambda p: p.pdo_number[node_name]
    )


def rpdos_of(node_name: str) -> list[Pdo]:
    return sorted(
        (p for p in PDOS if node_name in p.consumers), key=lambda p: p.pdo_number[node_name]
    )


@dataclass(frozen=True, slots=True)
class DriveScaling:
    """Encoder counts to cable millimetres: pulley radius, gear ratio, encoder resolution.

    Maxon EC-4pole with the 66:1 gearhead 326665 and the ENC 16 EASY encoder (1024 counts per
    turn, quadrature: 4096 increments per motor turn). The pulley radius is the cartridge's.
    """

    pulley_radius_mm: float = 20.0
    gear_ratio: float = 66.0
    increments_per_motor_rev: int = 4096
    #: cable millimetres per increment, computed once: both ends convert every PDO with it
    mm_per_count: float = field(init=False)

    def __post_init__(self) -> None:
        circumference = 2.0 * math.pi * self.pulley_radius_mm
        per_count = circumference / (self.gear_ratio * self.increments_per_motor_rev)
        object.__setattr__(self, "mm_per_count", per_count)

    def counts(self, mm: float) -> int:
        return round(mm / self.mm_per_count)

    def mm(self, counts: float) -> float:
        return counts * self.mm_per_count


_install({})

"""Each node's configuration from its DCF (CiA 306), downloaded by canopen and read back.

A DCF is the device's EDS with a ``ParameterValue`` on every object the master sets: the PDO
communication and mapping records, the heartbeat producer (0x1017) and consumer (0x1016), and on
the drives the CiA 402 objects the safe state rests on (0x6007, 0x605A, 0x605E, 0x6085), the
mode, the ramps and the velocity limit (0x607F). The project's are in ``firmware_py/dcf/``,
every value with a comment that says why; a lab with other nodes names its own files in the
configuration's ``[nodes.*]``.

The download is canopen's own, ``RemoteNode.load_configuration``: the PDOs through its PDO
maps (invalidate, clear the mapping, write the entries and the count, validate, as CiA 301
asks), then every other writable object that has a value. Where it falls short for a master
that must not move a motor on a wrong configuration, this module completes it:

* it logs and goes on after an SDO timeout, and after a refusal as read-only (abort
  0x06010002, "a workaround for broken implementations"): so every write is recorded on its
  way out (``RecordingSdo``) and read back afterwards, and a value that did not land stops the
  boot with the object, the value written and the value read;
* it does not check a file against anything: ``plan_mismatches`` holds the DCF's PDOs and
  heartbeats to the bus plan the master decodes with, so a file and the plan cannot disagree
  on the wire.
"""

from __future__ import annotations

import configparser
import contextlib
import io
import logging
import re
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import canopen
from canopen.objectdictionary import ObjectDictionary, ODArray, ODRecord
from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError

from firmware_py.canbus import plan
from firmware_py.canbus.od import variable

DCF_DIR = Path(__file__).resolve().parent.parent / "dcf"
#: the project's file for each node of the plan (the IMUs share one: nothing in it depends on
#: the leg but the node ID)
DEFAULT_DCF = {
    "drive_left": "drive_left.dcf",
    "drive_right": "drive_right.dcf",
    "imu_left": "imu.dcf",
    "imu_right": "imu.dcf",
    "loadcell": "loadcell.dcf",
}
PDO_NOT_VALID = 0x80000000
COMM_AND_MAPPING = {"r": (0x1400, 0x1600), "t": (0x1800, 0x1A00)}


class ConfigurationError(ValueError):
    """A device file that cannot configure its node: unreadable, or not the bus plan's."""


def dcf_path(n: plan.Node, override: str | Path | None = None) -> Path:
    if override is not None:
        return Path(override)
    return DCF_DIR / DEFAULT_DCF[n.name]


def load_dcf(n: plan.Node, path: str | Path | None = None) -> ObjectDictionary:
    """The node's DCF as canopen reads it, ``$NODEID`` resolved with the plan's node ID. A
    file that pins another node ID in [DeviceComissioning] is refused (canopen would take the
    given ID over the file's without a word). The file is read once and parsed whole once,
    by canopen (a boot reads five, and the parse is most of the in-process engine's boot)."""
    file = dcf_path(n, path)
    try:
        text = file.read_text(encoding="utf-8")
    except (OSError, ValueError) as exc:
        raise ConfigurationError(f"{n.name}: cannot read {file}: {exc}") from None
    pinned = _commissioned_node_id(text, file)
    if pinned is not None and pinned != n.node_id:
        raise ConfigurationError(
            f"{n.name}: {file.name} is for node {pinned}, the installation has node {n.node_id}"
        )
    source = io.StringIO(text)
    source.name = str(file)  # canopen picks the format by the name's suffix
    try:
        return canopen.import_od(source, n.node_id)
    except (ValueError, KeyError, configparser.Error) as exc:
        raise ConfigurationError(f"{n.name}: cannot read {file}: {exc}") from None


_COMMISSIONING = re.compile(r"^\[DeviceComissioning\][^\n]*\n(.*?)(?=^\[|\Z)", re.M | re.S)


def _commissioned_node_id(text: str, file: Path) -> int | None:
    """[DeviceComissioning] NodeID of a DCF's ``text`` (CiA 306), None where it names none.
    Only that section is parsed here; an error anywhere else is canopen's to report."""
    section = _COMMISSIONING.search(text)
    if section is None:
        return None
    parser = configparser.RawConfigParser(inline_comment_prefixes=(";",))
    parser.optionxform = str  # type: ignore[assignment,method-assign]
    try:
        parser.read_string(f"[DeviceComissioning]\n{section.group(1)}", source=str(file))
        value = parser.get("DeviceComissioning", "NodeID", fallback=None)
        return int(value, 0) if value else None
    except (configparser.Error, ValueError) as exc:
        raise ConfigurationError(f"cannot read {file}: {exc}") from None


@dataclass(frozen=True)
class Identity:
    """What 0x1018 must read: vendor, product, revision from [DeviceInfo]; the serial number
    only where the file pins one unit (a ``ParameterValue`` on 0x1018:4)."""

    vendor_id: int
    product_code: int
    revision: int
    serial: int | None


def identity(od: ObjectDictionary) -> Identity:
    info = od.device_information
    serial = None
    if 0x1018 in od and 4 in od[0x1018]:
        serial = od[0x1018][4].value
    return Identity(info.vendor_number, info.product_number, info.revision_number, serial)


# -- the file against the plan ------------------------------------------------------------------
def _value(od: ObjectDictionary, index: int, subindex: int) -> int | None:
    """What the file leaves the object at: its value, else the device's default."""
    var = variable(od, index, subindex)
    if var is None:
        return None
    return var.value if var.value is not None else var.default


def _pdo_numbers(od: ObjectDictionary, comm: int) -> list[int]:
    return [number for number in range(1, 513) if comm + number - 1 in od]


def of_the_plans_make(od: ObjectDictionary, n: plan.Node) -> bool:
    """Whether the file describes the device the plan names (vendor and product): its PDOs
    must map the plan's very objects. A device of another make (a lab's own IMU) maps its
    own objects, and its PDOs are held to the plan's layout only: the master decodes a
    frame by its bytes, each field's size and place (``firmware_py.canbus.codec``)."""
    info = od.device_information
    return (info.vendor_number, info.product_number) == (n.vendor_id, n.product_code)


def plan_mismatches(od: ObjectDictionary, n: plan.Node) -> list[str]:
    """Where the DCF's PDOs and heartbeats differ from the bus plan (empty: they agree)."""
    problems: list[str] = []
    same_make = of_the_plans_make(od, n)
    planned = {"r": plan.rpdos_of(n.name), "t": plan.tpdos_of(n.name)}
    for kind, (comm, _) in COMM_AND_MAPPING.items():
        by_number = {p.pdo_number[n.name]: p for p in planned[kind]}
        numbers = _pdo_numbers(od, comm)
        for number in by_number.keys() - set(numbers):
            name = by_number[number].name
            problems.append(f"{kind.upper()}PDO {number} ({name}) is not in the file")
        for number in numbers:
            pdo = by_number.get(number)
            problems += _pdo_mismatches(od, kind, number, pdo, n.name, same_make)
    if _value(od, 0x1017, 0) != plan.heartbeat_ms(n):
        problems.append(
            f"0x1017 heartbeat {_value(od, 0x1017, 0)} ms, the plan {plan.heartbeat_ms(n)} ms"
        )
    if n.kind == "drive":
        consumer = (plan.CONTROLLER.node_id << 16) | plan.heartbeat_consumer_ms(plan.CONTROLLER)
        found = _value(od, 0x1016, 1)
        if found != consumer:
            problems.append(
                f"0x1016:1 consumer 0x{found or 0:08X}, the plan 0x{consumer:08X} (node "
                f"{plan.CONTROLLER.node_id}, {plan.heartbeat_consumer_ms(plan.CONTROLLER)} ms)"
            )
    return problems


def _pdo_mismatches(
    od: ObjectDictionary,
    kind: str,
    number: int,
    pdo: plan.Pdo | None,
    node: str,
    same_make: bool = True,
) -> list[str]:
    comm, mapping = (base + number - 1 for base in COMM_AND_MAPPING[kind])
    label = f"{kind.upper()}PDO {number} (0x{comm:04X})"
    cob = _value(od, comm, 1) or 0
    if pdo is None:
        return [] if cob & PDO_NOT_VALID else [f"{label} is valid (0x{cob:X}) but not in the plan"]
    problems = []
    if cob != pdo.cob_id:
        problems.append(f"{label} COB-ID 0x{cob:X}, the plan's {pdo.name} 0x{pdo.cob_id:X}")
    if _value(od, comm, 2) != pdo.transmission_type:
        problems.append(
            f"{label} transmission type {_value(od, comm, 2)}, the plan {pdo.transmission_type}"
        )
    count = _value(od, mapping, 0) or 0
    entries = [_value(od, mapping, sub) for sub in range(1, count + 1)]
    wanted = [(i << 16) | (s << 8) | bits for i, s, bits in pdo.mapping_for(node)]
    if not same_make:  # another make's objects: the layout, field by field, in bits
        entries = [(e or 0) & 0xFF for e in entries]
        if entries != [w & 0xFF for w in wanted]:
            problems.append(
                f"{label} maps fields of {entries} bits, the plan's {pdo.name} "
                f"{[w & 0xFF for w in wanted]}"
            )
        return problems
    if entries != wanted:
        shown = ", ".join(f"0x{e or 0:08X}" for e in entries)
        problems.append(
            f"{label} maps [{shown}], the plan's {pdo.name} "
            f"[{', '.join(f'0x{e:08X}' for e in wanted)}]"
        )
    return problems


def configured_objects(od: ObjectDictionary) -> list[tuple[int, int]]:
    """(index, subindex) of every object the file gives a value, in the file's order."""
    out = []
    for obj in od.values():
        members = obj.values() if isinstance(obj, ODRecord | ODArray) else [obj]
        out += [(v.index, v.subindex) for v in members if v.value is not None]
    return out


# -- the download, recorded, and the read-back --------------------------------------------------
@dataclass(frozen=True)
class Write:
    index: int
    subindex: int
    data: bytes


class RecordingSdo:
    """Wraps an SDO client's ``download``: every write is kept, in order, before it goes out
    (a write the node refuses is the last one kept, so the error can name its value)."""

    def __init__(self, download: Callable[..., None]) -> None:
        self.download_inner = download
        self.writes: list[Write] = []

    def __call__(self, index: int, subindex: int, data: bytes, *args, **kwargs) -> None:
        self.writes.append(Write(index, subindex, bytes(data)))
        self.download_inner(index, subindex, data, *args, **kwargs)


class DownloadFailed(Exception):
    """The node refused a write of the configuration, or did not answer it."""

    def __init__(self, write: Write | None, cause: Exception) -> None:
        super().__init__(str(cause))
        self.write = write
        self.cause = cause


def download(remote: canopen.RemoteNode) -> list[Write]:
    """``load_configuration`` with every SDO write recorded. A refused or unanswered write
    raises ``DownloadFailed`` with that write; the writes are returned for the read-back."""
    recorder = RecordingSdo(remote.sdo.download)
    remote.sdo.download = recorder  # type: ignore[method-assign]  # the variables call it
    try:
        with _canopen_refusal_log_fixed():
            remote.load_configuration()
    except (SdoAbortedError, SdoCommunicationError) as exc:
        raise DownloadFailed(recorder.writes[-1] if recorder.writes else None, exc) from None
    finally:
        del remote.sdo.download  # the class's method again
        _unsubscribe_pdo_maps(remote)
    return recorder.writes


class _SubindexOfPlainVariable(logging.Filter):
    """canopen 2.4 logs a refused write of a plain variable as ``0x%04X:%02X`` with subindex
    None, which fails to format (a "Logging error" traceback on stderr in place of the line):
    the record is given subindex 0, as CiA 301 numbers a plain variable."""

    def filter(self, record: logging.LogRecord) -> bool:
        args = record.args
        if isinstance(args, tuple) and len(args) == 3 and args[1] is None:
            record.args = (args[0], 0, args[2])
        return True


@contextlib.contextmanager
def _canopen_refusal_log_fixed() -> Iterator[None]:
    logger = logging.getLogger("canopen.node.remote")
    fix = _SubindexOfPlainVariable()
    logger.addFilter(fix)
    try:
        yield
    finally:
        logger.removeFilter(fix)


def _unsubscribe_pdo_maps(remote: canopen.RemoteNode) -> None:
    """canopen's maps subscribe to their PDOs on the network as they are read; the master
    decodes PDOs with the plan's codecs (``firmware_py.canbus.codec``), not a second time."""
    for pdo_map in (*remote.rpdo.map.values(), *remote.tpdo.map.values()):
        if pdo_map.enabled and pdo_map.cob_id is not None:
            with contextlib.suppress(KeyError, ValueError):
                remote.network.unsubscribe(pdo_map.cob_id, pdo_map.on_message)


def final_values(writes: list[Write]) -> dict[tuple[int, int], bytes]:
    """The value each object was left with: a COB-ID is written twice (invalid, then valid),
    a mapping count too (0, then the entries'), and the last write is what must read back."""
    final: dict[tuple[int, int], bytes] = {}
    for w in writes:
        final.pop((w.index, w.subindex), None)
        final[(w.index, w.subindex)] = w.data
    return final


def describe(od: ObjectDictionary, index: int, subindex: int, data: bytes) -> str:
    """A value as the dictionary types it (``0x1017:0 = 5``), raw hex where it cannot."""
    var = variable(od, index, subindex)
    try:
        value = var.decode_raw(data) if var is not None else None
    except (ValueError, TypeError, struct.error):
        value = None
    if value is None:
        return data.hex().upper()
    return f"0x{value:X}" if isinstance(value, int) and value > 9 else str(value)

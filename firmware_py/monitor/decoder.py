"""Turn bus frames into the signals a person wants to see: pure, no Rerun, no I/O.

Feed every frame (``feed(t, cob_id, data)``); ``drain()`` hands back what accumulated since the
last call as columns (entity path -> times and values), ready for a columnar send. Everything
comes from the bus plan and CANopen: PDOs by their layouts and scalings, the drives' statuswords
as CiA 402 state names, heartbeats as NMT states, EMCY codes with their CiA 301 meaning, and the
controller's own telemetry PDOs for what lives only inside it (desired force, command parts,
profile parameters, gait events).

The IMU nodes send pitch in the sensor frame; like the controller, the decoder calibrates on the
first half second of standing (mounting sign from the plan, offset from the samples) to show
segment angles. The load cells are zeroed on the same stretch, while the cables hang slack.

Entity paths (documented in the README)::

    /{left,right}/angles/{shank,foot,dorsiflexion}      deg, 100 Hz
    /{left,right}/force/{desired,measured}              N, 100 Hz / 1 kHz
    /{left,right}/force_vs_shank/stride_NNN             one stride's force over shank angle,
                                                        from its first stance sample to the
                                                        next contact (``StrideCurve``)
    /{left,right}/force_vs_shank/current                live only: the stride under way
    /{left,right}/velocity/{command,feedback,feedforward}   mm/s
    /{left,right}/profile/{mu,sigma1,sigma2}            deg, per stride
    /{left,right}/events                                foot contact, foot-off (text)
    /{left,right}/mode                                  supervisor mode changes (text)
    /{left,right}/drive/{state,position}                CiA 402 state (text), mm
    /{left,right}/moment                                biological moment (from the HIL's log)
    /bus/frames_per_s/{node}, /bus/frames_per_s_by_cob_id/{0xNNN}, /bus/load_percent,
    /bus/sync/{period_ms,jitter_ms} (a wall-clock log only: a lock-step log's SYNC is its clock),
    /bus/heartbeat_ms/{node} (each heartbeat's gap), /bus/heartbeat (gaps past the node's
    consumer time, text), /bus/nmt_changes (NMT states by name), /bus/emcy, /bus/problems
"""

from __future__ import annotations

import struct
from collections import defaultdict
from dataclasses import dataclass, field

from canopen.emcy import EmcyError

from firmware_py.canbus import cia402, plan
from firmware_py.canbus.busload import worst_case_bits
from firmware_py.canbus.codec import CODECS
from firmware_py.core.supervisor import Mode
from firmware_py.core.zeroing import CALIBRATION_SAMPLES

SIDES = ("left", "right")
STATS_WINDOW_S = 0.1
SYNC_PERIOD_S = 1.0 / plan.CONTROL_RATE_HZ
NMT_NAMES = {0: "BOOT-UP", 4: "STOPPED", 5: "OPERATIONAL", 127: "PRE-OPERATIONAL"}
MODE_NAMES = [m.name for m in Mode]


@dataclass(frozen=True)
class StrideCurve:
    """One stride's force over shank angle (the paper's Fig. 6, lower row): from the first
    stance sample to the next foot contact, (shank deg, measured N, desired N) per sample."""

    side: str
    index: int  # counted per leg from 0
    t_start: float
    t_end: float | None  # the next contact; None: the stride still open where the log ends
    points: tuple[tuple[float, float, float], ...]

    def curves(self) -> list[list[tuple[float, float]]]:
        """(shank, measured) and (shank, desired): the two curves of the plot."""
        return force_curves(self.points)


def force_curves(
    points: tuple[tuple[float, float, float], ...] | list[tuple[float, float, float]],
) -> list[list[tuple[float, float]]]:
    """(shank, measured force) and (shank, desired force) from (shank, measured, desired)."""
    return [[(s, f) for s, f, _ in points], [(s, d) for s, _, d in points]]


@dataclass
class Columns:
    """What one ``drain`` returns: per entity, times and values; the strides completed."""

    scalars: dict[str, tuple[list[float], list[float]]] = field(default_factory=dict)
    texts: dict[str, tuple[list[float], list[str], list[str]]] = field(default_factory=dict)
    strips: dict[str, tuple[float, list[list[tuple[float, float]]]]] = field(default_factory=dict)
    strides: list[StrideCurve] = field(default_factory=list)

    def empty(self) -> bool:
        return not (self.scalars or self.texts or self.strips or self.strides)


def node_of(cob_id: int) -> str:
    """The node a COB-ID belongs to: the producer of a PDO, else by CiA 301's function codes."""
    pdo = plan.PDO_BY_COB.get(cob_id)
    if pdo is not None:
        return pdo.producer
    if cob_id in (plan.SYNC_COB_ID, plan.NMT_COB_ID):
        return "controller"
    node_id = cob_id & 0x7F
    node = plan.NODE_BY_ID.get(node_id)
    if node is not None and (cob_id & 0x780) in (0x080, 0x580, 0x600, 0x700):
        return plan.CONTROLLER.name if (cob_id & 0x780) == 0x600 else node.name
    return "unknown"


class BusDecoder:
    def __init__(
        self,
        scaling: plan.DriveScaling | None = None,
        bitrate: int = 1_000_000,
        live: bool = False,
    ) -> None:
        """``live``: the stride under way is sent as it grows (``force_vs_shank/current``);
        from a log only the completed strides are, each at its own time."""
        self.live = live
        self.scaling = scaling or plan.DriveScaling()
        self.bitrate = bitrate
        self.frames = 0
        self.unknown = 0
        self.malformed = 0
        self._scalars: dict[str, tuple[list[float], list[float]]] = defaultdict(lambda: ([], []))
        self._texts: dict[str, tuple[list[float], list[str], list[str]]] = defaultdict(
            lambda: ([], [], [])
        )
        self._strips: dict[str, tuple[float, list[list[tuple[float, float]]]]] = {}
        self._last_sync: float | None = None
        self._window_start: float | None = None
        self._window_frames: dict[str, int] = defaultdict(int)
        self._window_cobs: dict[int, int] = defaultdict(int)
        self._sync_periods: list[float] = []
        self._window_bits = 0
        self._nmt: dict[str, int] = {}
        self._heartbeat_t: dict[str, float] = {}
        self._wall_clock_sync = False  # a SYNC period off the whole 1 ms seen: real time
        self._drive_state: dict[str, str] = {}
        self._mode: dict[str, str] = {}
        self._imu_raw: dict[str, list[tuple[float, float]]] = {s: [] for s in SIDES}
        self._imu_zero: dict[str, tuple[float, float]] = {}
        self._force_raw: list[tuple[float, float]] = []
        self._force_zero: tuple[float, float] | None = None
        self._force = {s: 0.0 for s in SIDES}
        self._f_des = {s: 0.0 for s in SIDES}
        self._shank = {s: 0.0 for s in SIDES}
        self._stride: dict[str, list[tuple[float, float, float]]] = {s: [] for s in SIDES}
        self._stride_start: dict[str, float] = {}
        self._strides_done: dict[str, int] = {s: 0 for s in SIDES}
        self._completed: list[StrideCurve] = []
        self._unknown_ids: set[int] = set()
        self._handlers = {plan.SYNC_COB_ID: self._on_sync}
        for p in plan.PDOS:
            self._handlers[p.cob_id] = getattr(
                self,
                "_on_" + p.name.rsplit("_", 1)[0].lower()
                if p.name.endswith(("LEFT", "RIGHT"))
                else "_on_" + p.name.lower(),
            )

    # -- input ------------------------------------------------------------------------------
    def feed(self, t: float, cob_id: int, data: bytes) -> None:
        self.frames += 1
        self._stats(t, cob_id, len(data))
        handler = self._handlers.get(cob_id)
        try:
            if handler is not None:
                handler(t, cob_id, data)
            elif 0x701 <= cob_id <= 0x77F:
                self._on_heartbeat(t, cob_id, data)
            elif 0x081 <= cob_id <= 0x0FF:
                self._on_emcy(t, cob_id, data)
            elif cob_id == plan.NMT_COB_ID or 0x581 <= cob_id <= 0x67F:
                pass  # NMT commands and SDO: boot traffic, seen in the frame counts
            else:
                self.unknown += 1
                if cob_id not in self._unknown_ids:
                    self._unknown_ids.add(cob_id)
                    self._text(
                        "/bus/problems", t, f"unknown COB-ID 0x{cob_id:03X}: skipped", "WARN"
                    )
        except (struct.error, ValueError, IndexError) as exc:
            self.malformed += 1
            self._text(
                "/bus/problems",
                t,
                f"malformed frame 0x{cob_id:03X} ({len(data)} bytes): {exc}",
                "WARN",
            )

    def finish(self) -> None:
        """At the end of a log: each leg's stride still open goes out as it stands (shown from
        its start on), so a log cut mid-stride shows that stride at its end."""
        for side in SIDES:
            self._complete_stride(side, None)

    def problem(self, t: float, message: str) -> None:
        """A problem outside any frame (a bad log line), for the same problem log."""
        self.malformed += 1
        self._text("/bus/problems", t, message, "WARN")

    def drain(self) -> Columns:
        out = Columns(
            dict(self._scalars), dict(self._texts), dict(self._strips), list(self._completed)
        )
        self._scalars.clear()
        self._texts.clear()
        self._strips.clear()
        self._completed.clear()
        return out

    # -- helpers ----------------------------------------------------------------------------
    def _scalar(self, path: str, t: float, value: float) -> None:
        times, values = self._scalars[path]
        times.append(t)
        values.append(value)

    def _text(self, path: str, t: float, text: str, level: str = "INFO") -> None:
        times, texts, levels = self._texts[path]
        times.append(t)
        texts.append(text)
        levels.append(level)

    def _stats(self, t: float, cob_id: int, length: int) -> None:
        if self._window_start is None:
            self._window_start = t
        elif t - self._window_start >= STATS_WINDOW_S:
            span = t - self._window_start
            for node, count in self._window_frames.items():
                self._scalar(f"/bus/frames_per_s/{node}", t, count / span)
            for cob, count in self._window_cobs.items():
                self._scalar(f"/bus/frames_per_s_by_cob_id/0x{cob:03X}", t, count / span)
            if len(self._sync_periods) > 1 and self._wall_clock_sync:
                mean = sum(self._sync_periods) / len(self._sync_periods)
                var = sum((p - mean) ** 2 for p in self._sync_periods) / len(self._sync_periods)
                self._scalar("/bus/sync/jitter_ms", t, 1000.0 * var**0.5)
            self._sync_periods.clear()
            self._window_cobs.clear()
            self._scalar("/bus/load_percent", t, 100.0 * self._window_bits / span / self.bitrate)
            self._window_frames.clear()
            self._window_bits = 0
            self._window_start = t
        self._window_frames[node_of(cob_id)] += 1
        self._window_cobs[cob_id] += 1
        self._window_bits += worst_case_bits(min(length, 8))

    # -- frames -----------------------------------------------------------------------------
    def _on_sync(self, t: float, cob_id: int, data: bytes) -> None:
        """The SYNC's period and jitter, where they say something: on the wall clock. In a
        lock-step log the SYNC *is* the clock (every period exactly 1 ms), so its timing is
        left out until a period shows the wall clock (one not a whole SYNC period)."""
        if self._last_sync is not None:
            period = t - self._last_sync
            if not self._wall_clock_sync and abs(period - SYNC_PERIOD_S) > 1e-6:
                self._wall_clock_sync = True
            if self._wall_clock_sync:
                self._scalar("/bus/sync/period_ms", t, 1000.0 * period)
                self._sync_periods.append(period)
        self._last_sync = t

    def _on_heartbeat(self, t: float, cob_id: int, data: bytes) -> None:
        node = plan.NODE_BY_ID.get(cob_id - 0x700)
        name = node.name if node else f"node_{cob_id - 0x700}"
        state = data[0]
        last = self._heartbeat_t.get(name)
        self._heartbeat_t[name] = t
        if last is not None:
            gap_ms = 1000.0 * (t - last)
            self._scalar(f"/bus/heartbeat_ms/{name}", t, gap_ms)
            allowed = plan.heartbeat_consumer_ms(node) if node is not None else None
            if allowed is not None and gap_ms > allowed:
                self._text(
                    "/bus/heartbeat",
                    t,
                    f"{name}: no heartbeat for {gap_ms:.0f} ms (its consumer allows {allowed})",
                    "WARN",
                )
        if self._nmt.get(name) != state:
            self._nmt[name] = state
            self._text("/bus/nmt_changes", t, f"{name}: {NMT_NAMES.get(state, state)}")

    def _on_emcy(self, t: float, cob_id: int, data: bytes) -> None:
        node = plan.NODE_BY_ID.get(cob_id - 0x080)
        name = node.name if node else f"node_{cob_id - 0x080}"
        code, register = struct.unpack_from("<HB", data)
        if code & 0xFF00 == 0:
            self._text("/bus/emcy", t, f"{name}: error reset", "INFO")
            return
        desc = EmcyError(code, register, bytes(data[3:8]), t).get_desc()
        self._text(
            "/bus/emcy",
            t,
            f"{name}: EMCY 0x{code:04X} ({desc}), error register 0x{register:02X}",
            "ERROR",
        )

    def _on_drive_cmd(self, t: float, cob_id: int, data: bytes) -> None:
        for side, counts in zip(SIDES, CODECS["DRIVE_CMD"].unpack_raw(data), strict=True):
            self._scalar(f"/{side}/velocity/command", t, self.scaling.mm(counts))

    def _on_drive_fb(self, t: float, cob_id: int, data: bytes) -> None:
        pdo = plan.PDO_BY_COB[cob_id]
        side = plan.NODE_BY_NAME[pdo.producer].side
        position, status = CODECS[pdo.name].unpack_raw(data)
        self._scalar(f"/{side}/drive/position", t, self.scaling.mm(position))
        state = cia402.decode_statusword(status).value
        if self._drive_state.get(side) != state:
            self._drive_state[side] = state
            level = "ERROR" if "Fault" in state else "INFO"
            self._text(f"/{side}/drive/state", t, f"{pdo.producer}: {state}", level)

    def _on_loadcell(self, t: float, cob_id: int, data: bytes) -> None:
        raw = CODECS["LOADCELL"].unpack(data)
        if self._force_zero is None:
            self._force_raw.append(raw)
            if len(self._force_raw) >= 10 * CALIBRATION_SAMPLES:
                n = len(self._force_raw)
                self._force_zero = (
                    sum(r[0] for r in self._force_raw) / n,
                    sum(r[1] for r in self._force_raw) / n,
                )
            zero = (0.0, 0.0)
        else:
            zero = self._force_zero
        for i, side in enumerate(SIDES):
            self._force[side] = raw[i] - zero[i]
            self._scalar(f"/{side}/force/measured", t, self._force[side])

    def _on_imu(self, t: float, cob_id: int, data: bytes) -> None:
        pdo = plan.PDO_BY_COB[cob_id]
        side = plan.NODE_BY_NAME[pdo.producer].side
        shank_raw, _, foot_raw, _ = CODECS[pdo.name].unpack(data)
        zero = self._imu_zero.get(side)
        if zero is None:
            samples = self._imu_raw[side]
            samples.append((shank_raw, foot_raw))
            if len(samples) < CALIBRATION_SAMPLES:
                return
            zero = (
                sum(s[0] for s in samples) / len(samples),
                sum(s[1] for s in samples) / len(samples),
            )
            self._imu_zero[side] = zero
        sign = plan.IMU_MOUNTING_SIGN[side]
        shank = sign * (shank_raw - zero[0])
        foot = sign * (foot_raw - zero[1])
        self._shank[side] = shank
        self._scalar(f"/{side}/angles/shank", t, shank)
        self._scalar(f"/{side}/angles/foot", t, foot)
        self._scalar(f"/{side}/angles/dorsiflexion", t, shank + foot)

    def _on_drive_ctrl(self, t: float, cob_id: int, data: bytes) -> None:
        pdo = plan.PDO_BY_COB[cob_id]
        (word,) = CODECS[pdo.name].unpack_raw(data)
        side = plan.NODE_BY_NAME[pdo.consumers[0]].side
        self._text(f"/{side}/drive/state", t, f"controlword 0x{word:04X}")

    def _on_telemetry(self, t: float, cob_id: int, data: bytes) -> None:
        pdo = plan.PDO_BY_COB[cob_id]
        side = "left" if pdo.name.endswith("LEFT") else "right"
        f_des, v_fb, v_ff, state, _stride = CODECS[pdo.name].unpack(data)
        state = int(state)
        self._f_des[side] = f_des
        self._scalar(f"/{side}/force/desired", t, f_des)
        self._scalar(f"/{side}/velocity/feedback", t, v_fb)
        self._scalar(f"/{side}/velocity/feedforward", t, v_ff)
        code = state & plan.STATE_MODE_MASK
        mode = MODE_NAMES[code] if code < len(MODE_NAMES) else "?"
        if self._mode.get(side) != mode:
            self._mode[side] = mode
            self._text(f"/{side}/mode", t, mode, "ERROR" if mode == "FAULT" else "INFO")
        if state & plan.STATE_FOOT_CONTACT:
            self._text(f"/{side}/events", t, "foot contact")
            self._close_stride(side, t)
        if state & plan.STATE_FOOT_OFF:
            self._text(f"/{side}/events", t, "foot-off")
        if state & plan.STATE_STANCE:
            if not self._stride[side]:
                self._stride_start[side] = t
            self._stride[side].append((self._shank[side], self._force[side], f_des))
            if self.live and len(self._stride[side]) % 10 == 0:
                curves = force_curves(self._stride[side])
                self._strips[f"/{side}/force_vs_shank/current"] = (t, curves)

    def _close_stride(self, side: str, t: float) -> None:
        if self._complete_stride(side, t):
            self._strides_done[side] += 1
        self._stride[side] = []

    def _complete_stride(self, side: str, t_end: float | None) -> bool:
        """The leg's stride so far out as a ``StrideCurve`` (ended at ``t_end``; None: still
        open where the log ends), where it has enough samples to draw."""
        points = self._stride[side]
        if len(points) <= 2:
            return False
        index, start = self._strides_done[side], self._stride_start[side]
        self._completed.append(StrideCurve(side, index, start, t_end, tuple(points)))
        return True

    def _on_profile(self, t: float, cob_id: int, data: bytes) -> None:
        pdo = plan.PDO_BY_COB[cob_id]
        side = "left" if pdo.name.endswith("LEFT") else "right"
        mu, sigma1, sigma2, accepted, _ = CODECS[pdo.name].unpack(data)
        self._scalar(f"/{side}/profile/mu", t, mu)
        self._scalar(f"/{side}/profile/sigma1", t, sigma1)
        self._scalar(f"/{side}/profile/sigma2", t, sigma2)
        if not accepted:
            self._text(f"/{side}/events", t, "profile update rejected (abnormal stride)", "WARN")

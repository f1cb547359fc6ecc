"""Send decoded bus signals to Rerun: batched columnar sends, and a default layout.

The decoder accumulates columns; this sink sends each entity's batch with one
``rr.send_columns`` call on the ``bus_time`` timeline (the frames' own timestamps: simulated
time in lock-step), so a second of the full bus costs a few dozen calls, not thousands.
"""

from __future__ import annotations

import datetime
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from firmware_py.monitor.decoder import SIDES, Columns, StrideCurve

TIMELINE = "bus_time"
MEASURED_COLOR = (220, 50, 47)
DESIRED_COLOR = (38, 139, 210)
AXIS_COLOR = (150, 150, 150)

# One colour per kind of signal, the same on both legs, and distinct within each panel (the
# Okabe-Ito colour-blind safe palette, with the force pair kept red and blue): Rerun's own
# colours come from a hash of the path, so one signal had two colours on the two legs and two
# signals of a panel could share one.
_BLUE, _ORANGE, _GREEN, _SKY = (0, 114, 178), (230, 159, 0), (0, 158, 115), (86, 180, 233)
_VERMILLION, _PURPLE, _YELLOW, _GREY = (213, 94, 0), (204, 121, 167), (240, 228, 66), (90, 90, 90)
SIGNAL_COLORS: dict[str, tuple[int, int, int]] = {
    "measured": MEASURED_COLOR,
    "desired": DESIRED_COLOR,
    "shank": _BLUE,
    "foot": _ORANGE,
    "dorsiflexion": _GREEN,
    "command": _GREY,
    "feedback": _VERMILLION,
    "feedforward": _SKY,
    "mu": _PURPLE,
    "sigma1": _BLUE,
    "sigma2": _ORANGE,
    "moment": _GREEN,
    "position": _BLUE,
    "controller": _GREY,
    "drive_left": _BLUE,
    "drive_right": _SKY,
    "imu_left": _ORANGE,
    "imu_right": _YELLOW,
    "loadcell": _GREEN,
    "unknown": _PURPLE,
    "load_percent": _VERMILLION,
    "period_ms": _BLUE,
    "jitter_ms": _ORANGE,
}
#: per-stride values: markers, one a stride, not a line joining them
POINT_SERIES = ("/profile/",)

# Force over shank angle is drawn in a 2D view, whose Y axis points down and which has no axes
# of its own: the plot's coordinates are x = shank angle (deg) and y = -force * FORCE_SCALE,
# so force goes up, 100 N spans 40 units beside 90 deg of shank, and the axes, their ticks
# and their units are drawn as entities (``_axes``). Each stride is an entity of its own,
# logged at its first stance sample and cleared at the next contact: at any time cursor the
# view shows the stride under it (from a log the stride is complete there already), never an
# older one and never two.
FORCE_SCALE = 0.4
SHANK_RANGE = (-30.0, 60.0)  # deg, the x axis
FORCE_RANGE = (0.0, 140.0)  # N, the y axis
SHANK_TICKS = range(-30, 61, 10)
FORCE_TICKS = range(0, 141, 20)


def _linked() -> rrb.archetypes.TimeAxis:
    """Every time plot on one time axis: zooming one zooms all."""
    return rrb.archetypes.TimeAxis(link=rrb.components.LinkAxis.LinkToGlobal)


def _plot(origin: str, name: str, y_range: tuple[float, float] | None = None, **kw):
    """A time plot on the shared time axis. Its legend sits top left, where the default
    ranges leave headroom above the data and a run's start-up (standing, pretension) is
    flat: in the full-run view the legend covers no stride."""
    axis_y = rrb.archetypes.ScalarAxis(range=y_range) if y_range is not None else None
    legend = kw.pop("legend", rrb.Corner2D.LeftTop)
    return rrb.TimeSeriesView(
        origin=origin, name=name, axis_x=_linked(), axis_y=axis_y, plot_legend=legend, **kw
    )


TABS = ("left leg", "right leg", "bus")
WALL_CLOCK_AFTER_S = 1e9  # a stamp past 2001-09-09 is the wall clock, not simulated time

# the text logs' bodies name their source ("foot contact", "drive_left: EMCY 0x8130 ..."): the
# entity path column is dropped, which leaves the time column room for "+8.304 659s"
_BODY_SAYS_WHERE = rrb.archetypes.TextLogColumns(
    text_log_columns=[
        rrb.components.TextLogColumn("entitypath", visible=False),
        rrb.components.TextLogColumn("loglevel"),
        rrb.components.TextLogColumn("body"),
    ]
)


def _bus_time(seconds: float | list[float] | np.ndarray) -> np.ndarray:
    """Bus time as whole microseconds (a candump log's resolution): seconds as floats reach
    Rerun as 10.840999999 s, which its tables print in full and cut ("+10.84...")."""
    return np.round(np.asarray(seconds, dtype=float) * 1e6).astype("timedelta64[us]")


def _plotted(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """(shank deg, force N) into the plot's coordinates: force up (the view's Y is down)."""
    return [(shank, -force * FORCE_SCALE) for shank, force in points]


def _force_strips(curves: list[list[tuple[float, float]]]) -> rr.LineStrips2D:
    """A stride's measured and desired force over shank angle, as the plot draws them."""
    plotted = [_plotted(curve) for curve in curves]
    return rr.LineStrips2D(plotted, colors=[MEASURED_COLOR, DESIRED_COLOR], radii=[0.35])


def blueprint(active_tab: str | None = None) -> rrb.Blueprint:
    """A tab per leg, a tab for the bus (``TABS``); the time plots share one time axis."""

    def leg(side: str) -> rrb.Horizontal:
        # ranges: the signals' extents in level walking and running with room for the legend
        # (foot pitch -71..29 deg, cable force to ~120 N, the feedforward to ~-900 mm/s)
        over_time = rrb.Vertical(
            _plot(f"/{side}/angles", f"{side}: shank, foot, dorsiflexion (deg)", (-80.0, 60.0)),
            _plot(
                f"/{side}/force",
                f"{side}: cable force, desired and measured (N)",
                (-5.0, 170.0),
                contents=[f"/{side}/force/**"],
            ),
            _plot(f"/{side}/velocity", f"{side}: speed command and its parts (mm/s)", (-1000, 700)),
            _plot(f"/{side}/moment", f"{side}: biological ankle moment (N m/kg)", (-0.5, 2.5)),
            _plot(
                f"/{side}/drive",
                f"{side}: drive position (mm)",
                (-15.0, 60.0),
                contents=[f"/{side}/drive/position"],
            ),
            row_shares=[1.6, 1.0, 1.0, 1.0, 1.0],  # 140 deg: 10-deg ticks need 20 px each
        )
        per_stride = rrb.Vertical(
            rrb.Spatial2DView(
                origin=f"/{side}/force_vs_shank",
                name=f"{side}: force (N) over shank angle (deg), the stride at the cursor",
                visual_bounds=rrb.VisualBounds2D(
                    x_range=[SHANK_RANGE[0] - 12.0, SHANK_RANGE[1] + 6.0],
                    y_range=[-FORCE_RANGE[1] * FORCE_SCALE - 8.0, 10.0],
                ),
            ),
            _plot(
                f"/{side}/profile",
                f"{side}: profile mu, sigma1, sigma2 per stride (deg)",
                (0.0, 40.0),
            ),
            rrb.TextLogView(
                origin=f"/{side}",
                name=f"{side}: events, modes, drive states",
                contents=[f"/{side}/events", f"/{side}/mode", f"/{side}/drive/state"],
                columns=_BODY_SAYS_WHERE,
            ),
            row_shares=[2.2, 1.2, 1.6],
        )
        return rrb.Horizontal(over_time, per_stride, column_shares=[3.0, 2.0], name=f"{side} leg")

    # the bus's legends top right, over the headroom the ranges leave above the steady
    # traffic (the boot's SDO burst is at the left edge); a dozen COB-IDs need half a panel
    right = rrb.Corner2D.RightTop
    bus = rrb.Vertical(
        rrb.Horizontal(
            _plot("/bus/frames_per_s", "frames per second, per node", (0, 5000), legend=right),
            _plot(
                "/bus/frames_per_s_by_cob_id",
                "frames per second, per COB-ID",
                (0, 2200),
                legend=right,
            ),
        ),
        rrb.Horizontal(
            _plot("/bus/load_percent", "bus load, worst-case bits (%)", (0, 100), legend=right),
            _plot("/bus/heartbeat_ms", "heartbeat gaps per node (ms)", (0, 220), legend=right),
            _plot("/bus/sync", "SYNC period and jitter (ms): wall-clock logs only", legend=right),
        ),
        rrb.Horizontal(
            rrb.TextLogView(origin="/bus/nmt_changes", name="NMT states", columns=_BODY_SAYS_WHERE),
            rrb.TextLogView(
                origin="/bus",
                name="EMCY, heartbeats and problems",
                contents=["/bus/emcy", "/bus/problems", "/bus/heartbeat"],
                columns=_BODY_SAYS_WHERE,
            ),
        ),
        row_shares=[1.4, 1.0, 1.0],
        name="bus",
    )
    # by index: Rerun looks an active tab's name up among the views, not the containers
    index = TABS.index(active_tab) if active_tab is not None else None
    tabs = rrb.Tabs(leg("left"), leg("right"), bus, active_tab=index)
    return rrb.Blueprint(tabs, collapse_panels=True)


class RerunSink:
    """One Rerun recording: saved to a file, sent to a viewer, or both."""

    def __init__(
        self,
        name: str = "exo",
        save: Path | None = None,
        connect: str | None = None,
        spawn: bool = False,
        active_tab: str | None = None,
    ) -> None:
        self.rec = rr.RecordingStream("exo-shank", recording_id=None)
        self.rec.send_recording_name(name)
        bp = blueprint(active_tab)
        if save is not None:
            self.rec.save(str(save), default_blueprint=bp)
        elif connect is not None:
            self.rec.connect_grpc(connect, default_blueprint=bp)
        elif spawn:
            self.rec.spawn(default_blueprint=bp)
        self._styled: set[str] = set()
        self.samples: dict[str, int] = {}
        for side in SIDES:
            self._axes(f"/{side}/force_vs_shank")

    def _axes(self, origin: str) -> None:
        """The force-over-shank plot's frame: axes with ticks and their values, the units, the
        legend (static: at every time)."""
        x0, x1 = SHANK_RANGE
        top = -FORCE_RANGE[1] * FORCE_SCALE
        tick = 1.2
        lines = [[(x0, 0.0), (x1, 0.0)], [(x0, 0.0), (x0, top)]]
        lines += [[(x, 0.0), (x, tick)] for x in SHANK_TICKS]
        lines += [[(x0, -f * FORCE_SCALE), (x0 - tick, -f * FORCE_SCALE)] for f in FORCE_TICKS]
        self.rec.log(
            f"{origin}/axes/lines",
            rr.LineStrips2D(lines, colors=[AXIS_COLOR], radii=[0.15]),
            static=True,
        )
        labels = [(f"{x}", (x, 4.0)) for x in SHANK_TICKS]
        labels += [(f"{f}", (x0 - 6.0, -f * FORCE_SCALE)) for f in FORCE_TICKS]
        labels += [("shank angle (deg)", (x1 - 12.0, 8.0)), ("force (N)", (x0 - 6.0, top - 5.0))]
        self.rec.log(
            f"{origin}/axes/labels",
            rr.Points2D(
                [xy for _, xy in labels],
                labels=[text for text, _ in labels],
                colors=[AXIS_COLOR],
                radii=[0.01],
                show_labels=True,
            ),
            static=True,
        )
        # the legend: a swatch of each curve with its name to the right (a point's label is
        # drawn centred below it, hence the offsets)
        swatch_x = x1 - 30.0
        rows = [(top + 1.0, "measured", MEASURED_COLOR), (top + 6.0, "desired", DESIRED_COLOR)]
        self.rec.log(
            f"{origin}/axes/legend/swatches",
            rr.LineStrips2D(
                [[(swatch_x, y), (swatch_x + 6.0, y)] for y, _, _ in rows],
                colors=[color for _, _, color in rows],
                radii=[0.35],
            ),
            static=True,
        )
        self.rec.log(
            f"{origin}/axes/legend/names",
            rr.Points2D(
                [(swatch_x + 14.0, y - 1.6) for y, _, _ in rows],
                labels=[name for _, name, _ in rows],
                colors=[color for _, _, color in rows],
                radii=[0.01],
                show_labels=True,
            ),
            static=True,
        )

    def log_start(self, stamp: float) -> None:
        """The first frame's own time stamp, bus time 0: on a wall-clock log, when it began."""
        when = {"first_frame_stamp_s": stamp}
        if stamp > WALL_CLOCK_AFTER_S:
            start = datetime.datetime.fromtimestamp(stamp, datetime.UTC)
            when["first_frame_utc"] = start.isoformat(timespec="microseconds")
        self.rec.send_property("bus_log", rr.AnyValues(**when))

    def send_stride(self, stride: StrideCurve) -> None:
        """One stride's curves, shown from its start to the next contact (module comment)."""
        path = f"/{stride.side}/force_vs_shank/stride_{stride.index:03d}"
        self.rec.set_time(TIMELINE, duration=_bus_time(stride.t_start))
        self.rec.log(path, _force_strips(stride.curves()))
        if stride.t_end is not None:  # else: the log ends in it
            self.rec.set_time(TIMELINE, duration=_bus_time(stride.t_end))
            self.rec.log(path, rr.Clear(recursive=False))
            # live, the stride under way was shown as it grew: it is this one now
            self.rec.log(f"/{stride.side}/force_vs_shank/current", rr.Clear(recursive=False))
        self.samples[path] = self.samples.get(path, 0) + 1

    def _style(self, path: str) -> None:
        """Each series' name and colour (``SIGNAL_COLORS``), once; per-stride values as
        markers."""
        if path in self._styled:
            return
        self._styled.add(path)
        name = path.rsplit("/", 1)[-1]
        color = SIGNAL_COLORS.get(name)
        colors = [color] if color else None
        if any(kind in path for kind in POINT_SERIES):
            series = rr.SeriesPoints(names=name, colors=colors, marker_sizes=[4.0])
        else:
            series = rr.SeriesLines(names=name, colors=colors)
        self.rec.log(path, series, static=True)

    def send(self, cols: Columns) -> None:
        for path, (times, values) in cols.scalars.items():
            self._style(path)
            rr.send_columns(
                path,
                indexes=[rr.TimeColumn(TIMELINE, duration=_bus_time(times))],
                columns=rr.Scalars.columns(scalars=np.asarray(values)),
                recording=self.rec,
            )
            self.samples[path] = self.samples.get(path, 0) + len(times)
        for path, (times, texts, levels) in cols.texts.items():
            rr.send_columns(
                path,
                indexes=[rr.TimeColumn(TIMELINE, duration=_bus_time(times))],
                columns=rr.TextLog.columns(text=texts, level=levels),
                recording=self.rec,
            )
            self.samples[path] = self.samples.get(path, 0) + len(times)
        for path, (t, strips) in cols.strips.items():  # live: the stride under way
            self.rec.set_time(TIMELINE, duration=_bus_time(t))
            self.rec.log(path, _force_strips(strips))
            self.samples[path] = self.samples.get(path, 0) + 1
        for stride in cols.strides:
            self.send_stride(stride)

    def send_moment(self, t: np.ndarray, moments: dict[str, np.ndarray]) -> None:
        """The HIL's biological ankle moment (N m/kg), where a run's ground truth has it."""
        for side in SIDES:
            if side in moments:
                path = f"/{side}/moment"
                self._style(path)
                rr.send_columns(
                    path,
                    indexes=[rr.TimeColumn(TIMELINE, duration=_bus_time(t))],
                    columns=rr.Scalars.columns(scalars=moments[side]),
                    recording=self.rec,
                )
                self.samples[path] = self.samples.get(path, 0) + len(t)

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()

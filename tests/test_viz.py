"""The Rerun listener: a recorded bus log into an .rrd, read back with Rerun's own reader."""

import itertools
import shutil

import can
import pyarrow.compute as pc
import pytest
import rerun as rr

from firmware_py.canbus import plan
from firmware_py.cli import main
from firmware_py.monitor.decoder import CALIBRATION_SAMPLES
from jobs.run import RunOptions, run_job


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("vizrun")
    run_job(RunOptions(gait_cycles=2, out_dir=out, can="virtual:viz"))
    return out


def _read_rrd(path, tombstones=False):
    """Every column of the recording on the bus_time timeline, through Rerun's catalog (with
    ``tombstones``, the clears too)."""
    with rr.server.Server(host="127.0.0.1", port=0, datasets={"run": [str(path)]}) as server:
        client = server.client()
        dataset = client.get_dataset("run")
        return dataset.reader(
            index="bus_time", include_tombstone_columns=tombstones
        ).to_arrow_table()


def _rows(table, entity, component):
    column = f"{entity}:{component}"
    assert column in table.schema.names, f"{column} missing"
    return pc.count(table[column]).as_py()


def test_rrd_holds_every_frame_the_log_holds(recorded_run, tmp_path, capsys):
    rrd = tmp_path / "run.rrd"
    assert main(["viz", str(recorded_run / "bus.log"), "--save", str(rrd)]) == 0
    assert "0 unknown, 0 malformed" in capsys.readouterr().out
    # a recording has one row per entity and time: frames that share a timestamp (the boot-up
    # frames at t = 0) are one row, so count distinct times
    times: dict[int, set[float]] = {}
    for msg in can.LogReader(str(recorded_run / "bus.log")):
        times.setdefault(msg.arbitration_id, set()).add(msg.timestamp)
    counts = {cob: len(ts) for cob, ts in times.items()}
    table = _read_rrd(rrd)
    cob = {p.name: p.cob_id for p in plan.PDOS}
    assert _rows(table, "/left/force/measured", "Scalars:scalars") == counts[cob["LOADCELL"]]
    assert _rows(table, "/right/drive/position", "Scalars:scalars") == counts[cob["DRIVE_FB_RIGHT"]]
    assert _rows(table, "/left/velocity/command", "Scalars:scalars") == counts[cob["DRIVE_CMD"]]
    assert _rows(table, "/left/force/desired", "Scalars:scalars") == counts[cob["TELEMETRY_LEFT"]]
    assert (
        _rows(table, "/left/angles/shank", "Scalars:scalars")
        == counts[cob["IMU_LEFT"]] - CALIBRATION_SAMPLES + 1
    )
    assert _rows(table, "/right/profile/mu", "Scalars:scalars") == counts[cob["PROFILE_RIGHT"]]
    # a lock-step log: the SYNC is its clock, its period is not shown
    assert "/bus/sync/period_ms:Scalars:scalars" not in table.schema.names
    # a gap per heartbeat after the first (boot frames share t = 0: rows are distinct times)
    assert _rows(table, "/bus/heartbeat_ms/drive_left", "Scalars:scalars") >= counts[0x70A] - 1
    assert _rows(table, "/left/moment", "Scalars:scalars") > 0  # from the run's hil.npz
    for path in ("/left/events", "/left/mode", "/left/drive/state", "/bus/nmt_changes"):
        assert _rows(table, path, "TextLog:text") > 0, path
    assert any(n.startswith("/bus/frames_per_s/loadcell:") for n in table.schema.names)
    # the log's times to the microsecond, as it holds them (floats once came in as 10.840999999 s)
    log_us = {round(t * 1e6) for ts in times.values() for t in ts}
    rrd_us = {t.value / 1000 for t in table["bus_time"].to_pandas() if t is not None}
    assert all(us.is_integer() for us in rrd_us)
    assert {us for us in rrd_us if us <= max(log_us)} <= log_us | {0}


def test_bad_input_is_reported_and_skipped(recorded_run, tmp_path, capsys):
    log = tmp_path / "damaged.log"
    lines = (recorded_run / "bus.log").read_text().splitlines()[:3000]
    lines.insert(100, "this is not a candump line")
    lines.insert(200, "(1.000000) can0 123#0102")  # a COB-ID the plan does not know
    log.write_text("\n".join(lines) + "\n(1.2345")  # truncated last line
    rrd = tmp_path / "damaged.rrd"
    assert main(["viz", str(log), "--save", str(rrd)]) == 0
    out = capsys.readouterr().out
    assert "1 unknown, 2 malformed" in out
    table = _read_rrd(rrd)
    assert _rows(table, "/bus/problems", "TextLog:text") == 3


def test_a_wall_clock_log_counts_from_its_first_frame(recorded_run, tmp_path, capsys):
    """A real-time session's log is stamped in seconds since 1970; its recording's time runs
    from 0 at the first frame, as a lock-step log's does (else the axes read "+20 808d")."""
    epoch = 1_797_833_143.217876
    lines = (recorded_run / "bus.log").read_text().splitlines()[:20000]
    shifted = tmp_path / "wall.log"
    with shifted.open("w") as out:
        for line in lines:
            stamp, rest = line[1:].split(")", 1)
            out.write(f"({float(stamp) + epoch:.6f}){rest}\n")
    rrd = tmp_path / "wall.rrd"
    assert main(["viz", str(shifted), "--save", str(rrd), "--until", "1.5"]) == 0
    capsys.readouterr()
    times = [t.value / 1e9 for t in _read_rrd(rrd)["bus_time"].to_pandas() if t is not None]
    last_in_log = float(lines[-1][1:].split(")")[0])
    assert min(times) >= 0.0 and max(times) < min(1.5, last_in_log) + 1e-6


def test_other_log_formats(recorded_run, tmp_path, capsys):
    asc = tmp_path / "run.asc"
    with can.Logger(str(asc)) as writer:
        for i, msg in enumerate(can.LogReader(str(recorded_run / "bus.log"))):
            writer.on_message_received(msg)
            if i > 5000:
                break
    assert main(["viz", str(asc), "--save", str(tmp_path / "asc.rrd")]) == 0
    assert "0 unknown" in capsys.readouterr().out


def test_viz_usage_errors(tmp_path, capsys):
    assert main(["viz", "--save", str(tmp_path / "x.rrd")]) == 2
    assert main(["viz", str(tmp_path / "missing.log"), "--save", str(tmp_path / "x.rrd")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_run_with_viz_writes_a_recording(tmp_path):
    if shutil.which("python3") is None:
        pytest.skip("no python3 for the listener process")
    out = tmp_path / "live"
    run_job(RunOptions(gait_cycles=1, out_dir=out, viz=True))  # hub: a live listener process
    table = _read_rrd(out / "run.rrd")
    assert _rows(table, "/left/force/measured", "Scalars:scalars") > 1000


def test_force_over_shank_shows_the_stride_under_the_cursor(recorded_run, tmp_path):
    """Issue 15: one entity per stride, both curves in it, logged at its first stance sample
    and cleared at the next contact: at any time the view holds the stride under the cursor
    and no other (from a log the stride is complete there already)."""
    rrd = tmp_path / "run.rrd"
    assert main(["viz", str(recorded_run / "bus.log"), "--save", str(rrd)]) == 0
    table = _read_rrd(rrd, tombstones=True)
    times = table["bus_time"].to_pylist()
    for side in ("left", "right"):
        prefix = f"/{side}/force_vs_shank/stride_"
        strides = sorted({n.split(":")[0] for n in table.schema.names if n.startswith(prefix)})
        assert strides, f"no stride of the {side} leg"
        assert strides == [f"{prefix}{k:03d}" for k in range(len(strides))]
        shown = []
        for entity in strides:
            rows = [
                (times[i], v)
                for i, v in enumerate(table[f"{entity}:LineStrips2D:strips"].to_pylist())
                if v
            ]
            clear = f"{entity}:Clear:is_recursive"
            clears = (
                [times[i] for i, v in enumerate(table[clear].to_pylist()) if v is not None]
                if clear in table.schema.names
                else []
            )
            last = entity == strides[-1]
            # the log's last stride may still be open where it ends: shown from its start on
            assert len(rows) == 1 and (len(clears) == 1 or (last and not clears)), entity
            (start, strips) = rows[0]
            end = clears[0] if clears else None
            assert len(strips) == 2 and all(len(s) > 2 for s in strips), entity  # both curves
            assert end is None or start < end, entity
            shown.append((start, end))
        # one at a time: each stride's span ends before the next one's begins
        for (_, end), (start, _) in itertools.pairwise(shown):
            assert end is not None and end <= start


def test_viz_tab_choices_are_the_blueprints_tabs():
    """``exo viz --tab`` names the tabs literally (the CLI does not import Rerun to start)."""
    from firmware_py.cli import build_parser
    from firmware_py.monitor.rerun_sink import TABS

    viz = build_parser()._subparsers._group_actions[0].choices["viz"]
    tab = next(a for a in viz._actions if "--tab" in a.option_strings)
    assert tuple(tab.choices) == TABS

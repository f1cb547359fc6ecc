"""The main job: the controller assisting an emulated person, over CANopen, with a report.

Three ways to put the two programs on one bus:

* the default: the HIL and the controller as **separate processes** on a local hub that the
  HIL process itself serves (``--can serve:127.0.0.1:0``, ``socketcand_server``); the
  controller (and a Rerun listener) join it with python-can's socketcand client, and the HIL
  writes ``bus.log`` in the bus's single frame order (``exo bus-hub`` is the same hub as a
  process of its own, for programs started by hand);
* ``--can socketcan:vcan0`` (or ``can0``): the same two processes on SocketCAN, with a recorder
  on the bus writing ``bus.log``;
* ``--can virtual``: both in **this process**, one thread, on the in-memory bus
  (``jobs.engine``).

Lock-step by default: each SYNC advances simulated time by 1 ms and the controller sends the
next SYNC as soon as its cycle is done, so a run is deterministic for a seed and as fast as the
machine allows. ``--realtime``: SYNC on the wall clock at 1 kHz.

**Lock-step over processes shares one CPU.** A lock-step cycle is a relay: the controller
sends, the HIL (the hub) computes and answers, the controller computes; only one of them ever
has work. Spread over CPUs, each hand-over wakes an idle CPU, which costs ~70 us here (a
cross-process round trip: 145 us; on one CPU, 18 us), twice a cycle. On one CPU each
hand-over is a plain context switch, and the run is about twice as fast (``exo bench``).
Real-time runs are left to the scheduler.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import can
import numpy as np

from firmware_py.canbus.recording import bus_logger
from firmware_py.installation import load_installation
from hil.device import device_json
from hil.faults import parse_fault
from hil.rig import SIDES, Rig
from jobs.metrics import format_report, leg_strides, summarize
from jobs.options import (
    RunOptions,
    controller_config,
    controller_params,
    make_rig,
    rig_config,
    usable_cpus,
)

__all__ = [
    "RunOptions",
    "controller_config",
    "controller_params",
    "format_report",
    "make_rig",
    "rig_config",
    "run_job",
]

HIL_READY = "HIL ready"
HUB_HOST = "127.0.0.1"
PROCESS_TIMEOUT_S = 1800.0


def hil_args(opts: RunOptions) -> list[str]:
    args = [
        "--activity",
        opts.activity,
        "--speed",
        str(opts.speed),
        "--gait-cycles",
        str(opts.gait_cycles),
        "--subject",
        opts.subject,
        "--seed",
        str(opts.seed),
        "--perturb",
        opts.perturb,
        "--stand",
        str(opts.stand_s),
        "--device",
        opts.device,
        "--out",
        str(opts.out_dir),
    ]
    if opts.slope_deg is not None:
        args += ["--slope", str(opts.slope_deg)]
    for fault in opts.faults:
        args += ["--fault", fault]
    if opts.realtime:
        args.append("--realtime")
    if opts.vendor_dcf is not None:
        args += ["--drive-od", str(opts.vendor_dcf)]
    if opts.config is not None:
        args += ["--installation", str(opts.config)]
    return args


def controller_args(opts: RunOptions, duration: float) -> list[str]:
    args = [
        "--config",
        str(controller_config(opts)),
        "--subject",
        opts.subject,
        "--assist",
        str(opts.assist),
        "--duration",
        f"{duration:.3f}",
        "--out",
        str(opts.out_dir),
        "--no-bus-log",  # the HIL serving the hub writes the run's bus.log, in the bus's order
    ]
    if opts.estimator is not None:
        args += ["--estimator", opts.estimator]
    return [*args, "--realtime"] if opts.realtime else args


def _exo(*args: str) -> list[str]:
    return [sys.executable, "-m", "firmware_py.cli", *args]


def viz_listener_command(spec: str, rrd: Path, lockstep: bool) -> list[str]:
    """A live Rerun listener on the bus that saves ``rrd`` and ends with the run."""
    lock = ["--lockstep"] if lockstep else []
    return _exo("viz", "--live", "--can", spec, "--exit-on-stop", "--save", str(rrd), *lock)


def _run_processes(
    opts: RunOptions,
    spec: str,
    duration: float,
    hil_extra: tuple[str, ...] = (),
    startup_cpus: set[int] | None = None,
) -> None:
    """The HIL process and the controller's start together; once the HIL listens, the Rerun
    listener if asked, then the controller is handed the bus; the HIL and the listener end when
    the controller stops the network. The HIL's ready line names the bus the others join (a
    serving HIL's own port). ``startup_cpus``: where the controller may start, beside the HIL
    (default: where this process runs)."""
    kills = any(parse_fault(f).name == "controller-kill" for f in opts.faults)
    hil = subprocess.Popen(
        _exo("hil", "--can", spec, *hil_args(opts), *hil_extra),
        stdout=subprocess.PIPE,
        stdin=subprocess.PIPE if kills else None,  # where it is told whom to kill
        text=True,
    )
    # The controller starts at once and imports while the HIL starts, on another CPU where
    # there is one (0.4 s of a run's start); it waits for its bus on stdin (``--can -``) and
    # joins the run's CPUs before it gets it.
    shared_cpus = os.sched_getaffinity(0)
    ctrl = subprocess.Popen(
        _exo("controller", "--can", "-", *controller_args(opts, duration)),
        stdin=subprocess.PIPE,
        text=True,
    )
    others = (startup_cpus or shared_cpus) - shared_cpus
    with contextlib.suppress(OSError):  # the controller may have exited (a bad argument)
        os.sched_setaffinity(ctrl.pid, others or shared_cpus)
    listener = None
    try:
        assert hil.stdout is not None
        line = hil.stdout.readline()
        if HIL_READY not in line:
            raise RuntimeError(f"the HIL process did not start: {line.strip()!r}")
        join = line.strip().rpartition(" on ")[2]
        if opts.viz:
            listener = subprocess.Popen(
                viz_listener_command(join, opts.out_dir / "run.rrd", lockstep=not opts.realtime),
                stdout=subprocess.PIPE,
                text=True,
            )
            assert listener.stdout is not None
            listener.stdout.readline()  # "listening on ...": it has joined the bus
        _hand_bus(ctrl, join, shared_cpus)
        if kills:
            assert hil.stdin is not None
            hil.stdin.write(f"{ctrl.pid}\n")
            hil.stdin.flush()
        status = ctrl.wait(timeout=PROCESS_TIMEOUT_S)
        if status not in (0, 1) and not (kills and status == -signal.SIGKILL):
            raise RuntimeError(f"the controller process failed (status {status})")
        hil.wait(timeout=60)
        if listener is not None:
            listener.wait(timeout=120)
    finally:
        for proc in (hil, listener, ctrl):
            if proc is not None and proc.poll() is None:
                proc.terminate()
                proc.wait(timeout=10)


def _hand_bus(ctrl: subprocess.Popen, join: str, cpus: set[int]) -> None:
    """The controller onto the run's CPUs, then its bus on its stdin. One that has already
    exited (it refused an argument, and said why) is left to the caller's ``wait``."""
    assert ctrl.stdin is not None
    with contextlib.suppress(OSError):
        os.sched_setaffinity(ctrl.pid, cpus)
        ctrl.stdin.write(f"{join}\n")
        ctrl.stdin.close()


def _save_rrd(opts: RunOptions) -> None:
    """run.rrd from the run's bus log (and its ground truth): no cost during the run."""
    from firmware_py.monitor.app import visualize_log
    from firmware_py.monitor.rerun_sink import RerunSink

    sink = RerunSink(f"run {opts.out_dir.name}", save=opts.out_dir / "run.rrd")
    try:
        visualize_log(opts.out_dir / "bus.log", sink)
    finally:
        sink.close()


def _run_in_process(opts: RunOptions, rig: Rig, duration: float) -> None:
    """Both programs in this process, one thread, on the in-memory bus (``jobs.engine``)."""
    from firmware_py.master.app import write_outputs
    from hil.app import write_truth
    from jobs.engine import run_engine

    run = run_engine(
        rig,
        controller_params(opts),
        duration,
        realtime=opts.realtime,
        drive_od=opts.vendor_dcf,
        log_path=opts.out_dir / "bus.log",
        log=print,
    )
    write_truth(opts.out_dir, run.nodes)
    if run.master is not None:
        unwritten = write_outputs(opts.out_dir, run.master, run.result)
        if unwritten:
            raise RunError("the controller's log could not be written: " + "; ".join(unwritten))


def _run_on_socketcan(
    opts: RunOptions, spec: str, duration: float, startup_cpus: set[int] | None = None
) -> None:
    from firmware_py.canbus.transport import open_bus

    bus = open_bus(spec)
    logger = bus_logger(str(opts.out_dir / "bus.log"), lockstep=not opts.realtime)
    notifier = can.Notifier(bus, [logger], 0.05)
    try:
        _run_processes(opts, spec, duration, startup_cpus=startup_cpus)
    finally:
        notifier.stop()
        logger.stop()
        bus.shutdown()


@contextmanager
def sharing_one_cpu(cpu: int | None) -> Iterator[None]:
    """This thread, and the threads and processes it starts, on ``cpu`` (None: unchanged)."""
    if cpu is None:
        yield
        return
    before = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {cpu})  # inherited by new threads and child processes
    try:
        yield
    finally:
        os.sched_setaffinity(0, before)


def lockstep_cpu(opts: RunOptions) -> int | None:
    """The CPU a run's processes share: lock-step over processes only (see the docstring)."""
    if opts.realtime or (opts.can or "").startswith("virtual"):
        return None
    return opts.cpu if opts.cpu is not None else usable_cpus()[0]


class RunError(RuntimeError):
    """A run that could not start (its identification failed), with the reason."""


def identify_first(opts: RunOptions) -> tuple[RunOptions, dict | None]:
    """Identify the device over the bus, unless told not to or the configuration already has
    a ``[device]`` table: the run's controller then loads ``OUT/identified.toml``."""
    from jobs.identify import identify_device

    if not opts.identify or controller_params(opts).device is not None:
        return opts, None
    path = opts.out_dir / "identified.toml"
    report = identify_device(opts, path)
    (opts.out_dir / "identification.json").write_text(json.dumps(report, indent=1) + "\n")
    print(report["summary"])
    if report["fault"]:
        raise RunError(f"identification failed: {report['fault']}")
    return dataclasses.replace(opts, config=path), report


def run_job(opts: RunOptions) -> dict:
    # the configuration's node IDs onto the bus plan, here (the in-process engine, a sweep's
    # worker) and in the HIL's process (``--installation``); the controller reads its --config
    load_installation(opts.config).apply()
    opts.out_dir.mkdir(parents=True, exist_ok=True)
    opts, identification = identify_first(opts)
    rig = make_rig(opts)  # the controller's duration and the report's description
    duration = rig.end_s
    started = time.perf_counter()
    machine_cpus = set(usable_cpus())
    with sharing_one_cpu(lockstep_cpu(opts)):
        if opts.can is None:  # the HIL is the hub (socketcand_server) and writes bus.log
            bus_log = ("--bus-log", str(opts.out_dir / "bus.log"))
            _run_processes(opts, f"serve:{HUB_HOST}:0", duration, bus_log, machine_cpus)
            transport = "the HIL's hub (separate processes)"
        elif opts.can.startswith("virtual"):
            _run_in_process(opts, rig, duration)
            transport = "the in-memory bus (one process, one thread)"
        else:
            _run_on_socketcan(opts, opts.can, duration, machine_cpus)
            transport = f"{opts.can} (separate processes)"
    wall = time.perf_counter() - started
    live_listener = opts.viz and not (opts.can or "").startswith("virtual")
    if opts.rrd or (opts.viz and not live_listener):
        _save_rrd(opts)  # one process on virtual: no separate listener, the log instead
    truth = dict(np.load(opts.out_dir / "hil.npz"))
    if not (opts.out_dir / "controller.json").exists():  # killed: its log died with it
        metrics = killed_controller_metrics(opts, truth, wall, transport)
        (opts.out_dir / "metrics.json").write_text(json.dumps(metrics, indent=1) + "\n")
        return metrics
    ctrl = dict(np.load(opts.out_dir / "controller.npz"))
    metrics = collect_metrics(opts, ctrl, truth, rig.description, wall, transport)
    metrics["device"] = device_json(rig.config.device, rig.config.subject.lever_arm_mm)
    metrics["identification"] = identification
    (opts.out_dir / "metrics.json").write_text(json.dumps(metrics, indent=1) + "\n")
    plot_run(opts, ctrl, truth)
    return metrics


def collect_metrics(
    opts: RunOptions,
    ctrl: dict[str, np.ndarray],
    truth: dict[str, np.ndarray],
    gait: str,
    wall: float,
    transport: str,
) -> dict:
    out = opts.out_dir
    strides = json.loads((out / "strides.json").read_text())
    info = json.loads((out / "controller.json").read_text())
    params = controller_params(opts)
    amplitude = params.amplitude_n
    limit = params.supervisor.max_speed_mm_s
    legs = {
        side: leg_strides(ctrl, truth, strides[side], side, amplitude, opts.gait_cycles, limit)
        for side in SIDES
    }
    simulated = float(ctrl["t"][-1]) if len(ctrl["t"]) else 0.0
    return {
        "activity": opts.activity,
        "speed": opts.speed,
        "gait_cycles": opts.gait_cycles,
        "subject": opts.subject,
        "assist": opts.assist,
        "seed": opts.seed,
        "amplitude_n": amplitude,
        "controller_config": str(controller_config(opts)),
        "admittance_b": params.stance.admittance_b,
        "imu_angle_correction": params.imu_angle_correction,
        "estimator": params.estimator.method,
        "gait_data": gait,
        "transport": transport,
        "realtime": opts.realtime,
        "simulated_s": simulated,
        "wall_s": wall,
        "real_time_ratio": simulated / wall,
        "loop_wall_s": info["loop_wall_s"],
        "loop_real_time_ratio": simulated / info["loop_wall_s"] if info["loop_wall_s"] else None,
        "fault": info["fault"],
        "timing": info["timing"],
        "faults": _faults(truth, ctrl),
        "strides": legs["left"],
        "right_strides": legs["right"],
        "left_summary": summarize(legs["left"]),
        "right_summary": summarize(legs["right"]),
    }


def killed_controller_metrics(
    opts: RunOptions, truth: dict[str, np.ndarray], wall: float, transport: str
) -> dict:
    """A run whose controller was killed (``controller-kill``) left no controller log: what
    the rig's truth and the bus log (complete, the hub wrote it) still tell."""
    return {
        "activity": opts.activity,
        "gait_cycles": opts.gait_cycles,
        "seed": opts.seed,
        "transport": transport,
        "wall_s": wall,
        "fault": "the controller was killed: its own log died with it (bus.log and hil.npz remain)",
        "faults": _faults(truth, None),
    }


def _faults(truth: dict[str, np.ndarray], ctrl: dict[str, np.ndarray] | None) -> list[dict]:
    """What each injected fault did (``jobs.fault_report``), from the onsets the HIL kept."""
    from jobs.fault_report import fault_records

    names, onsets = truth.get("fault_names", ()), truth.get("fault_onsets", ())
    effects = truth.get("fault_effects", np.full(len(onsets), np.nan))
    injected = [
        (parse_fault(str(n)), float(t), float(e))
        for n, t, e in zip(names, onsets, effects, strict=True)
    ]
    return fault_records(injected, ctrl, truth)


def plot_run(opts: RunOptions, ctrl: dict[str, np.ndarray], truth: dict[str, np.ndarray]) -> None:
    from jobs.plots import plot_left_leg

    plot_left_leg(
        ctrl,
        truth,
        opts.out_dir / "tracking.png",
        title=f"{opts.activity} {opts.speed} m/s, {opts.subject}, "
        f"{100 * opts.assist:.0f} % BW (left leg)",
    )

"""The ``exo`` command line: one entry point, one subcommand per job.

Bad input never gives a traceback: it gets one ``exo <command>: error: ...`` line on stderr and
exit status 2 (argparse's convention for usage errors).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Callable, Sequence
from datetime import datetime
from pathlib import Path

from firmware_py.config import ConfigError, load_config, resolve_config
from firmware_py.params import ESTIMATOR_METHODS, SUBJECTS, ControllerParams, EstimatorParams

EXIT_USAGE = 2


class CliError(Exception):
    """An error to report in one line with exit status 2."""


def _ranged(kind: type, low: float, high: float, rule: str):
    """An argparse type: ``kind`` (int or float) within [low, high], else ``rule`` as the
    one-line error."""

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number: {rule}") from None
        if not low <= value <= high:  # also refuses nan
            raise argparse.ArgumentTypeError(f"{text!r}: {rule}")
        return value

    return parse


_positive_float = _ranged(float, 1e-9, 1e9, "must be a positive number")
_fraction = _ranged(float, 1e-9, 0.4, "assistance from above 0 to 0.4 of body weight")
_count = _ranged(int, 1, 10**9, "must be a whole number, at least 1")
_slope = _ranged(float, -15.0, 15.0, "slopes from -15 to 15 deg")
_stand = _ranged(float, 1.0, 60.0, "standing time from 1 to 60 s")


def _fault(text: str) -> str:
    """A ``--fault`` value, checked here (a usage error, before any process starts)."""
    from hil.faults import FaultSpecError, parse_fault

    try:
        return parse_fault(text).text
    except FaultSpecError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


_bitrate = _ranged(int, 1, 1_000_000, "classic CAN runs at most 1 Mbit/s")
_port = _ranged(int, 0, 65535, "a port number is 0 to 65535")


def _params(args: argparse.Namespace) -> ControllerParams:
    params = (
        load_config(resolve_config(args.config))
        if getattr(args, "config", None)
        else ControllerParams()
    )
    subject = getattr(args, "subject", None)
    if subject:
        params = dataclasses.replace(params, subject=SUBJECTS[subject])
    estimator = getattr(args, "estimator", None)
    if estimator:
        params = dataclasses.replace(params, estimator=EstimatorParams(estimator))
    return params


def cmd_replay(args: argparse.Namespace) -> int:
    from firmware_py.replay import ReplayInputError, read_imu_csv, replay, result_json, write_json

    params = _params(args)
    try:
        recording = read_imu_csv(args.imu_csv)
    except ReplayInputError as exc:
        raise CliError(str(exc)) from None
    result = replay(recording, params, with_samples=args.samples, body_mass_kg=args.body_mass)
    doc = result_json(result, str(args.imu_csv), params, args.body_mass)
    try:
        write_json(doc, args.out)
    except OSError as exc:
        raise CliError(f"cannot write {args.out}: {exc.strerror}") from None
    print(f"{len(result.strides)} strides in {result.duration_s:.2f} s -> {args.out}")
    if result.strides:
        last = result.strides[-1].estimate.updated
        print(
            f"final profile: mu {last.mu:.2f} deg, sigma1 {last.sigma1:.2f} deg, "
            f"sigma2 {last.sigma2:.2f} deg"
        )
    return 0


def _can_spec(args: argparse.Namespace) -> str | None:
    """The --can flag, checked early so a typo is a usage error, not a crash later. ``-``:
    the first line of stdin (``exo run`` starts the controller while the HIL is still
    starting, and hands it the bus once the HIL has its port)."""
    from firmware_py.canbus.transport import TransportError, parse_can_spec

    if args.can == "-":
        args.can = sys.stdin.readline().strip()
        if not args.can:
            raise CliError("--can -: no bus on stdin")
    if args.can:
        try:
            parse_can_spec(args.can)
        except TransportError as exc:
            raise CliError(str(exc)) from None
    return args.can


def cmd_run(args: argparse.Namespace) -> int:
    from jobs.options import usable_cpus
    from jobs.run import RunError, RunOptions, format_report, run_job

    if args.cpu is not None and args.cpu not in usable_cpus():
        raise CliError(f"--cpu {args.cpu}: this process may use CPUs {usable_cpus()}")
    out = args.out or default_out_dir()
    config = None
    if args.config:
        config = resolve_config(args.config)
        load_config(config)  # a bad file is a usage error here, before any process starts
    opts = RunOptions(
        activity=args.activity,
        speed=walk_speed(args),
        gait_cycles=args.gait_cycles,
        subject=args.subject,
        assist=args.assist,
        out_dir=out,
        can=_can_spec(args),
        realtime=args.realtime,
        vendor_dcf=args.drive_od,
        perturb=args.perturb,
        slope_deg=args.slope,
        stand_s=args.stand,
        cpu=args.cpu,
        viz=args.viz,
        rrd=args.rrd,
        config=config,
        device=args.device,
        identify=not args.no_identify,
        faults=tuple(args.fault),
        estimator=args.estimator,
    )
    if len(args.seed) > 1:
        from jobs.sweep import format_sweep, seed_sweep

        results = seed_sweep(opts, args.seed, args.jobs)
        print(format_sweep(args.seed, results))
        print(f"results in {out}/seed-N/")
        return 1 if any(m["fault"] for m in results) else 0
    try:
        metrics = run_job(dataclasses.replace(opts, seed=args.seed[0]))
    except RunError as exc:
        print(f"exo run: {exc}", file=sys.stderr)
        return 1
    print(format_report(metrics))
    print(f"results in {out}/")
    return 1 if metrics["fault"] else 0


def cmd_identify(args: argparse.Namespace) -> int:
    import json

    from jobs.identify import identify_device
    from jobs.run import RunOptions

    config = resolve_config(args.config) if args.config else None
    if config is not None:
        load_config(config)
    opts = RunOptions(
        subject=args.subject, assist=args.assist, seed=args.seed, device=args.device, config=config
    )
    report = identify_device(opts, args.out)
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        print(report["summary"])
    if report["fault"]:
        print(f"identification failed: {report['fault']}", file=sys.stderr)
        return 1
    print(f"configuration written to {args.out}")
    return 0


def walk_speed(args: argparse.Namespace) -> float:
    """``--speed``, or the paper's session-1 speed for ``--activity``."""
    from jobs.experiments.protocols import session1_speed

    return args.speed if args.speed is not None else session1_speed(args.activity)


def default_out_dir(prefix: str = "") -> Path:
    """runs/<time>/ (runs/<prefix>-<time>/), where a run's files go unless told."""
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path("runs") / (f"{prefix}-{stamp}" if prefix else stamp)


def cmd_experiment_robustness(args: argparse.Namespace) -> int:
    import json

    from jobs.experiments.robustness import format_report, run_study

    out = args.out or default_out_dir("robustness")
    report = run_study(
        args.devices,
        args.seed,
        out,
        subject=args.subject,
        assist=args.assist,
        gait_cycles=args.gait_cycles,
        configurations=args.configurations,
        workers=args.jobs,
    )
    (out / "metrics.json").write_text(json.dumps(report, indent=1) + "\n")
    text = format_report(report)
    (out / "report.txt").write_text(text + "\n")
    print(json.dumps(report, indent=1) if args.json else text)
    print(f"written to {out}/ (metrics.json, report.txt, device-N/)", file=sys.stderr)
    return 0


def _paper_study(args: argparse.Namespace, name: str, files: str, **options) -> int:
    """One of the paper's protocols (``jobs.experiments.<name>``): run it on the identified
    device, write its outputs into ``--out`` and print its report (or its metrics)."""
    import importlib
    import json

    from jobs.experiments.study import ExperimentError

    study = importlib.import_module(f"jobs.experiments.{name}")
    out = args.out or default_out_dir(name.replace("_", "-"))
    try:
        report = getattr(study, f"run_{name}")(
            out,
            seed=args.seed,
            subject=args.subject,
            device=args.device,
            workers=args.jobs,
            estimator=args.estimator,
            **options,
        )
    except ExperimentError as exc:
        raise CliError(str(exc)) from None
    study.write_outputs(report, out)
    print(json.dumps(report, indent=1) if args.json else study.format_report(report))
    print(f"written to {out}/ (metrics.json, report.md, {files})", file=sys.stderr)
    return 0


def cmd_experiment_session1(args: argparse.Namespace) -> int:
    return _paper_study(args, "session1", "fig6_*.png, parameters.png", duration_s=args.duration)


def cmd_experiment_session2(args: argparse.Namespace) -> int:
    return _paper_study(args, "session2", "fig7_*.png")


def cmd_experiment_speed_change(args: argparse.Namespace) -> int:
    return _paper_study(args, "speed_change", "parameters.png")


def cmd_experiment_all(args: argparse.Namespace) -> int:
    """Sessions 1 and 2 and the speed-change test, each in its own folder under ``--out``."""
    import time

    out = args.out or default_out_dir("experiments")
    started = time.perf_counter()
    reports = []
    for study, handler in (
        ("session1", cmd_experiment_session1),
        ("session2", cmd_experiment_session2),
        ("speed-change", cmd_experiment_speed_change),
    ):
        sub_args = argparse.Namespace(**vars(args))
        sub_args.out = out / study
        sub_args.duration = 120.0
        sub_args.json = False
        print(f"== {study}", file=sys.stderr)
        status = handler(sub_args)
        if status:
            return status
        reports.append((sub_args.out / "report.md").read_text())
    from jobs.experiments.protocols import SESSION3_NOTE

    (out / "report.md").write_text("\n\n".join([*reports, f"# Session 3\n\n{SESSION3_NOTE}\n"]))
    print(f"all three in {time.perf_counter() - started:.0f} s: {out}/report.md", file=sys.stderr)
    return 0


def cmd_hil(args: argparse.Namespace) -> int:
    from firmware_py.installation import load_installation
    from hil.app import run_hil
    from jobs.run import HIL_READY, RunOptions, make_rig

    load_installation(args.installation).apply()

    opts = RunOptions(
        activity=args.activity,
        speed=walk_speed(args),
        gait_cycles=args.gait_cycles,
        subject=args.subject,
        seed=args.seed,
        perturb=args.perturb,
        slope_deg=args.slope,
        stand_s=args.stand,
        device=args.device,
        faults=tuple(args.fault),
    )

    def ready(join: str) -> None:  # a serving HIL names the bus others join
        print(f"{HIL_READY} on {join}", flush=True)

    nodes = run_hil(
        _can_spec(args),
        make_rig(opts),
        args.out,
        args.realtime,
        args.drive_od,
        ready=ready,
        bus_log=args.bus_log,
    )
    print(f"HIL done: {nodes.sync_count} SYNCs, {nodes.frames} frames", flush=True)
    return 0


def _installation(args: argparse.Namespace):
    """The configuration's [bus] and [nodes.*], applied to the bus plan before the bus opens."""
    from firmware_py.installation import load_installation

    config = getattr(args, "config", None)
    installation = load_installation(resolve_config(config) if config else None)
    installation.apply()
    return installation


def cmd_controller(args: argparse.Namespace) -> int:
    from firmware_py.master.app import run_controller
    from firmware_py.master.configuration import ConfigurationError
    from firmware_py.master.realtime import SyncUnavailable

    installation = _installation(args)
    if args.dry_run:
        from firmware_py.master.dry_run import dry_run_on, format_table

        try:
            checks = dry_run_on(_can_spec(args), args.realtime, dcf_files=installation.dcf_files)
        except ConfigurationError as exc:
            raise CliError(str(exc)) from None
        print(format_table(checks))
        return 0 if all(c.ok for c in checks) else 1
    params = _params(args)
    if args.assist is not None:
        params = dataclasses.replace(
            params, profile=dataclasses.replace(params.profile, assist_fraction=args.assist)
        )
    bus_log = args.bus_log
    if bus_log is None and args.out is not None and not args.no_bus_log:
        bus_log = args.out / "controller_bus.log"
    try:
        result = run_controller(
            _can_spec(args),
            params,
            args.duration,
            args.out,
            args.realtime,
            bus_log=bus_log,
            bus_log_max_bytes=round(args.bus_log_max_mb * 1024 * 1024),
            sync=args.sync,
            dcf_files=installation.dcf_files,
        )
    except SyncUnavailable as exc:
        raise CliError(str(exc)) from None
    if result.fault:
        print(f"controller stopped on a fault: {result.fault}", file=sys.stderr)
        return 1
    if result.unwritten:
        print("controller: its log could not be written where asked (above)", file=sys.stderr)
        return 1
    return 0


def cmd_viz(args: argparse.Namespace) -> int:
    from firmware_py.canbus.transport import TransportError, open_bus
    from firmware_py.monitor.app import visualize_live, visualize_log
    from firmware_py.monitor.rerun_sink import RerunSink

    if (args.log is None) == (not args.live):
        raise CliError("give a bus log to read, or --live to listen on the bus")
    if args.log is not None and not args.log.exists():
        raise CliError(f"{args.log}: no such file")
    spawn = args.save is None and args.connect is None
    name = args.log.name if args.log else f"live {args.can or 'bus'}"
    try:
        sink = RerunSink(
            name, save=args.save, connect=args.connect, spawn=spawn, active_tab=args.tab
        )
    except Exception as exc:  # rerun raises its own errors for a viewer that cannot start
        raise CliError(f"cannot open the Rerun sink: {exc} (use --save FILE.rrd)") from None
    started = time.perf_counter()
    try:
        if args.log is not None:
            decoder = visualize_log(args.log, sink, until=args.until)
        else:
            try:
                bus = open_bus(_can_spec(args))
            except TransportError as exc:
                raise CliError(str(exc)) from None
            try:
                print(f"listening on {args.can or 'the configured bus'}", flush=True)
                decoder = visualize_live(
                    bus,
                    sink,
                    lambda: False,
                    idle_stop_s=2.0 if args.exit_on_stop else None,
                    lockstep=args.lockstep,
                )
            except KeyboardInterrupt:
                decoder = None
            finally:
                bus.shutdown()
    finally:
        sink.close()
    if decoder is not None:
        elapsed = time.perf_counter() - started
        print(
            f"{decoder.frames} frames ({decoder.frames / elapsed:.0f} frames/s), "
            f"{decoder.unknown} unknown, {decoder.malformed} malformed"
            + (f" -> {args.save}" if args.save else "")
        )
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from jobs.bench import bench_json, format_table, run_bench
    from jobs.options import RunOptions

    opts = RunOptions(
        activity=args.activity, speed=args.speed, gait_cycles=args.gait_cycles, seed=args.seed
    )
    result = run_bench(opts, hub=not args.no_hub, repeat=args.repeat)
    print(bench_json(result) if args.json else format_table(result))
    return 0


def cmd_bus_load(args: argparse.Namespace) -> int:
    import json

    from firmware_py.canbus.busload import format_table, report

    installation = _installation(args)
    rep = report(args.bitrate or installation.bitrate)
    print(json.dumps(rep, indent=1) if args.json else format_table(rep))
    return 0 if rep["load_percent_worst"] <= rep["limit_percent"] else 1


def cmd_dbc(args: argparse.Namespace) -> int:
    from firmware_py.canbus import dbc

    _installation(args)
    path = args.path or dbc.default_path()
    text = dbc.render()
    if args.check:
        current = path.read_text() if path.exists() else ""
        if current != text:
            raise CliError(f"{path} is stale: run 'exo dbc' to regenerate it")
        print(f"{path} is up to date ({len(dbc.build_database().messages)} messages)")
        return 0
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    print(f"wrote {path}")
    return 0


def cmd_bus_hub(args: argparse.Namespace) -> int:
    from jobs.bus_hub import HOST, run_hub

    def ready(port: int) -> None:
        print(f"bus hub on {HOST}:{port}: join with --can socketcand:{HOST}:{port}", flush=True)

    stats = run_hub(args.port, args.log, ready=ready)
    print(f"hub stopped: {stats.frames} frames from {stats.clients_seen} clients")
    return 0


def _add_can(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--can",
        metavar="SPEC",
        help="virtual[:CHANNEL], socketcan:CHANNEL or socketcand:HOST:PORT; - reads it from "
        "stdin's first line (default: CAN_INTERFACE/CAN_CHANNEL from the environment)",
    )


def _device_choice(text: str) -> str:
    """--device: nominal, random or a device TOML file that loads."""
    if text in ("nominal", "random"):
        return text
    from hil.device import DeviceError, load_device

    try:
        load_device(text)
    except DeviceError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def _configurations(text: str) -> tuple[str, ...]:
    from jobs.experiments.robustness import CONFIGURATIONS

    names = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in names if n not in CONFIGURATIONS]
    if unknown or not names:
        raise argparse.ArgumentTypeError(
            f"{text!r}: a comma-separated list of {', '.join(CONFIGURATIONS)}"
        )
    return names


def _add_walker(p: argparse.ArgumentParser) -> None:
    """The paper's studies: whose walk (seed), which subject, on which device."""
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--subject", choices=sorted(SUBJECTS), default="P1")
    _add_device(p)
    _add_estimator_option(p)


def _add_study_outputs(p: argparse.ArgumentParser, name: str, json_help: str | None = None) -> None:
    """A study's worker processes, its folder and (with ``json_help``) its ``--json``."""
    p.add_argument(
        "--jobs",
        type=_ranged(int, 1, 256, "1 to 256 worker processes"),
        metavar="J",
        help="worker processes (default: the usable CPUs)",
    )
    p.add_argument("--out", type=Path, metavar="DIR", help=f"default runs/{name}-<time>/")
    if json_help is not None:
        p.add_argument("--json", action="store_true", help=json_help)


def _add_device(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--device",
        type=_device_choice,
        default="nominal",
        metavar="nominal|random|FILE.toml",
        help="the emulated exoskeleton (hil.device): the middle of every range, one drawn "
        "from the seed, or a file (default nominal)",
    )


def _add_walk(p: argparse.ArgumentParser, seeds: bool = False) -> None:
    p.add_argument(
        "--activity",
        choices=("LW", "LR", "RA", "RD"),
        default="LW",
        help="level walking, level running, ramp ascent, ramp descent",
    )
    p.add_argument(
        "--speed",
        type=_positive_float,
        metavar="M_S",
        help="treadmill speed (default: the paper's session-1 speed for the activity: "
        "LW 1.33, LR 2.2, RA 1.33, RD 1.33)",
    )
    p.add_argument("--gait-cycles", type=_count, default=30, metavar="N")
    p.add_argument("--subject", choices=sorted(SUBJECTS), default="P1")
    _add_device(p)
    if seeds:
        p.add_argument(
            "--seed",
            type=int,
            nargs="+",
            default=[0],
            metavar="N",
            help="one run per seed (several: a sweep, each in OUT/seed-N, --jobs at once)",
        )
        p.add_argument(
            "--jobs",
            type=_count,
            metavar="N",
            help="runs at once in a sweep of seeds (default: the CPUs this process may use)",
        )
    else:
        p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--perturb",
        choices=("none", "forward", "backward", "both", "session2", "slow"),
        default="none",
        help="belt perturbations: session 2 (forward, backward, both: +-80 %% in "
        "0.1 s; session2: as Data File S3's program times them) or Fig. S8 (slow: -50 %% at "
        "0.5 m/s^2)",
    )
    p.add_argument(
        "--slope",
        type=_slope,
        metavar="DEG",
        help="treadmill incline (default: RA +10, RD -10, else 0)",
    )
    p.add_argument(
        "--stand",
        type=_stand,
        default=5.0,
        metavar="S",
        help="standing still before the first step: calibration and pretension (default 5)",
    )
    p.add_argument("--realtime", action="store_true", help="SYNC on the wall clock at 1 kHz")
    p.add_argument(
        "--installation",
        type=Path,
        metavar="FILE.toml",
        help="emulate the nodes with the IDs of this configuration's [nodes.*] (the wiring of "
        "an installation; nothing else of the file is read)",
    )
    p.add_argument(
        "--drive-od",
        type=Path,
        metavar="FILE",
        help="dictionary of the drive emulators (default: the project's EDS; "
        "e.g. ../shared/eds/elmo_gold.dcf)",
    )
    from hil.faults import FAULTS

    p.add_argument(
        "--fault",
        type=_fault,
        action="append",
        default=[],
        metavar="NAME[:ARG][@T]",
        help="inject a fault at T s of simulated time (repeatable; hil/faults.py): "
        + ", ".join(FAULTS),
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="exo",
        description="Shank-angle-based soft ankle exoskeleton: controller, HIL rig and tools.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("run", help="the HIL rig with the controller: an emulated person walks")
    _add_walk(p, seeds=True)
    _add_estimator_option(p)
    p.add_argument(
        "--assist",
        type=_fraction,
        default=0.15,
        metavar="FRACTION",
        help="amplitude A as a fraction of body weight (default 0.15)",
    )
    p.add_argument("--out", type=Path, metavar="DIR", help="default runs/<time>/")
    p.add_argument(
        "--viz",
        action="store_true",
        help="show the run in Rerun: a live listener on the bus (run.rrd, and a "
        "viewer where there is a display)",
    )
    p.add_argument("--rrd", action="store_true", help="save run.rrd from the bus log after the run")
    p.add_argument(
        "--cpu",
        type=_ranged(int, 0, 4095, "a CPU number"),
        metavar="N",
        help="lock-step over processes: the CPU the hub, the HIL and the controller share "
        "(default: the first this process may use)",
    )
    p.add_argument(
        "--config",
        metavar="FILE.toml|NAME",
        help="controller parameters: a TOML file, or a packaged one by name (default "
        "emulated_rig: Table S1 with B tuned for the rig; table_s1: as printed)",
    )
    p.add_argument(
        "--can",
        metavar="SPEC",
        help="default: the HIL and the controller as separate processes, the HIL serving "
        "the local hub; virtual: both in this process; socketcan:vcan0",
    )
    p.add_argument(
        "--no-identify",
        action="store_true",
        help="run the configuration as given (e.g. table_s1 as printed, no [device] table): "
        "by default the controller first identifies the device over the bus",
    )
    p.set_defaults(handler=cmd_run)

    p = sub.add_parser(
        "identify",
        help="identify the emulated suit and drive over the bus, the wearer standing; "
        "writes a controller configuration with its [device] table",
    )
    p.add_argument("--subject", choices=sorted(SUBJECTS), default="P1")
    p.add_argument("--seed", type=int, default=0, help="draws --device random")
    _add_device(p)
    p.add_argument("--assist", type=_fraction, default=0.15, metavar="FRACTION")
    p.add_argument(
        "--config",
        metavar="FILE.toml|NAME",
        help="the base configuration (default emulated_rig); its [stance] k_all and "
        "admittance_b are replaced by what the device gives",
    )
    p.add_argument("--out", type=Path, default=Path("identified.toml"), metavar="FILE.toml")
    p.add_argument("--json", action="store_true", help="the estimates and the device's truth")
    p.set_defaults(handler=cmd_identify)

    p = sub.add_parser("experiment", help="studies on the rig: many runs, one report")
    studies = p.add_subparsers(dest="study", required=True, metavar="STUDY")
    p = studies.add_parser(
        "robustness",
        help="session 1's activities on N devices drawn over every range, each identified "
        "over the bus, beside Table S1 as printed and the twin (the device's truth)",
    )
    p.add_argument(
        "--devices", type=_ranged(int, 1, 1000, "1 to 1000 devices"), default=8, metavar="N"
    )
    p.add_argument("--seed", type=int, default=0, help="draws the devices and the walks")
    p.add_argument("--subject", choices=sorted(SUBJECTS), default="P1")
    p.add_argument("--assist", type=_fraction, default=0.15, metavar="FRACTION")
    p.add_argument(
        "--gait-cycles",
        type=_ranged(int, 8, 10**4, "at least 8: assistance starts after five silent strides"),
        default=25,
        metavar="N",
    )
    p.add_argument(
        "--configurations",
        type=_configurations,
        default=("identified", "table_s1", "twin"),
        metavar="LIST",
        help="comma-separated, of identified, table_s1, twin (default all three)",
    )
    _add_study_outputs(p, "robustness", json_help="print metrics.json instead of the table")
    p.set_defaults(handler=cmd_experiment_robustness)

    p = studies.add_parser(
        "session1",
        help="the paper's session 1: each activity two minutes at its speed, on a device "
        "identified over the bus; RMSE after settling and the settling cycles beside the paper's",
    )
    _add_walker(p)
    p.add_argument(
        "--duration",
        type=_ranged(float, 30.0, 3600.0, "30 to 3600 s of each activity"),
        default=120.0,
        metavar="S",
        help="walking per activity (default 120: the paper's two minutes)",
    )
    _add_study_outputs(p, "session1", json_help="print metrics.json instead of the report")
    p.set_defaults(handler=cmd_experiment_session1)

    p = studies.add_parser(
        "speed-change",
        help="Fig. S8: forty cycles of each activity, the belt slowed by half at 0.5 m/s^2 "
        "and back; the profile's parameters and r per cycle (Figs. S9-S12)",
    )
    _add_walker(p)
    _add_study_outputs(p, "speed-change", json_help="print metrics.json instead of the report")
    p.set_defaults(handler=cmd_experiment_speed_change)

    p = studies.add_parser(
        "session2",
        help="the paper's session 2: sixty cycles of each activity with four +-80 %% belt "
        "perturbations timed as Data File S3 does; r of the profile per cycle",
    )
    _add_walker(p)
    _add_study_outputs(p, "session2", json_help="print metrics.json instead of the report")
    p.set_defaults(handler=cmd_experiment_session2)

    p = studies.add_parser(
        "all", help="session 1, session 2 and the speed-change test, each in OUT/<study>/"
    )
    _add_walker(p)
    _add_study_outputs(p, "experiments")
    p.set_defaults(handler=cmd_experiment_all)

    p = sub.add_parser("hil", help="the HIL rig alone: emulated person, drives and sensors")
    _add_walk(p)
    _add_can(p)
    p.add_argument("--out", type=Path, metavar="DIR", help="write hil.npz (ground truth) here")
    p.add_argument(
        "--bus-log",
        type=Path,
        metavar="FILE",
        help="with --can serve:HOST:PORT: every frame on the bus, in its one order (candump)",
    )
    p.set_defaults(handler=cmd_hil)

    p = sub.add_parser("controller", help="the exoskeleton controller on a CANopen bus")
    _add_can(p)
    p.add_argument(
        "--duration",
        type=_positive_float,
        default=60.0,
        metavar="S",
        help="seconds of control (simulated in lock-step), then shutdown",
    )
    p.add_argument("--assist", type=_fraction, metavar="FRACTION")
    p.add_argument(
        "--realtime",
        action="store_true",
        help="SYNC on the wall clock at 1 kHz; asks for SCHED_FIFO, mlockall and a receive "
        "buffer, and ends with a timing report",
    )
    p.add_argument(
        "--sync",
        choices=("auto", "kernel", "python"),
        default="auto",
        help="in real time, who sends the SYNC: the kernel's broadcast manager "
        "(SocketCAN's send_periodic), the master's own clock, or auto: the kernel where the "
        "bus has it (default)",
    )
    p.add_argument("--out", type=Path, metavar="DIR", help="write the controller's log here")
    p.add_argument(
        "--bus-log",
        type=Path,
        metavar="FILE.log",
        help="every frame the controller sends and receives, candump -L (default "
        "OUT/controller_bus.log with --out)",
    )
    p.add_argument(
        "--bus-log-max-mb",
        type=_ranged(float, 0.01, 1e6, "a size in MB above 0"),
        default=500.0,
        metavar="MB",
        help="start a new bus log file past this size (default 500)",
    )
    p.add_argument("--no-bus-log", action="store_true", help="no bus log of the controller's own")
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="check the network and exit, the drives never enabled: identity, configuration "
        "written and read back, PDO rates and heartbeats with SYNC running, 0x1003 (exit 0 "
        "only if all match)",
    )
    _add_params_options(p)
    p.set_defaults(handler=cmd_controller)

    p = sub.add_parser("viz", help="show the bus and the control loop in Rerun")
    p.add_argument(
        "log",
        type=Path,
        nargs="?",
        metavar="LOG",
        help="a recorded bus log: candump .log, or .asc, .blf, ... (python-can)",
    )
    p.add_argument("--live", action="store_true", help="listen on the bus instead")
    _add_can(p)
    p.add_argument("--save", type=Path, metavar="FILE.rrd", help="write a recording file")
    p.add_argument(
        "--until",
        type=_positive_float,
        metavar="S",
        help="a log's frames before this bus time only, seconds from its first frame (the "
        "viewer opens at that moment)",
    )
    p.add_argument(
        "--tab", choices=("left leg", "right leg", "bus"), help="the tab the viewer opens on"
    )
    p.add_argument("--connect", metavar="URL", help="send to a running viewer (gRPC URL)")
    p.add_argument(
        "--exit-on-stop",
        action="store_true",
        help="live: end when the controller stops the network (NMT Stop)",
    )
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="live: the bus is run in lock-step; show simulated (SYNC) time",
    )
    p.set_defaults(handler=cmd_viz)

    p = sub.add_parser("bench", help="how fast the rig runs: one table (a benchmark, not a test)")
    p.add_argument("--activity", choices=("LW", "LR", "RA", "RD"), default="LW")
    p.add_argument("--speed", type=_positive_float, default=1.33, metavar="M_S")
    p.add_argument(
        "--gait-cycles",
        type=_ranged(int, 8, 10**6, "at least 8: assistance starts after five silent strides"),
        default=30,
        metavar="N",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-hub", action="store_true", help="leave out the run over the hub")
    p.add_argument(
        "--repeat",
        type=_ranged(int, 1, 100, "1 to 100 runs"),
        default=3,
        metavar="N",
        help="runs of each speed measurement; medians are reported (default 3)",
    )
    p.add_argument("--json", action="store_true", help="the figures as JSON")
    p.set_defaults(handler=cmd_bench)

    p = sub.add_parser("bus-load", help="worst-case bus load of the PDO plan")
    p.add_argument(
        "--bitrate",
        type=_bitrate,
        metavar="B",
        help="bit/s (default: the configuration's [bus] bitrate, 1000000 without one)",
    )
    p.add_argument("--json", action="store_true")
    p.add_argument(
        "--config",
        type=Path,
        metavar="FILE.toml",
        help="the node IDs and bitrate of an installation",
    )
    p.set_defaults(handler=cmd_bus_load)

    p = sub.add_parser("dbc", help="generate dbc/exo.dbc from the bus plan")
    p.add_argument("--check", action="store_true", help="fail when the committed file is stale")
    p.add_argument("--path", type=Path, help="default: dbc/exo.dbc of the checkout")
    p.add_argument(
        "--config",
        type=Path,
        metavar="FILE.toml",
        help="the COB-IDs of an installation's node IDs ([nodes.*]; write it with --path)",
    )
    p.set_defaults(handler=cmd_dbc)

    p = sub.add_parser("bus-hub", help="a local CAN hub (socketcand protocol, 127.0.0.1 only)")
    p.add_argument("--port", type=_port, default=29536)
    p.add_argument("--log", type=Path, metavar="FILE.log", help="record every frame (candump)")
    p.set_defaults(handler=cmd_bus_hub)

    p = sub.add_parser("replay", help="run the firmware's gait processing on an IMU CSV file")
    p.add_argument(
        "imu_csv",
        type=Path,
        metavar="IMU.csv",
        help="columns t, shank_angle, foot_angle [, shank_rate, foot_rate]",
    )
    p.add_argument("--out", type=Path, required=True, metavar="RESULT.json")
    p.add_argument(
        "--samples",
        action="store_true",
        help="also write every 100 Hz sample's phase and normalised desired force",
    )
    p.add_argument(
        "--body-mass",
        type=_positive_float,
        metavar="KG",
        help="also give the desired force in newtons for this body mass",
    )
    _add_params_options(p)
    p.set_defaults(handler=cmd_replay)
    return parser


def _add_params_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", type=Path, metavar="FILE.toml", help="controller parameters")
    p.add_argument("--subject", choices=sorted(SUBJECTS), help="Table S2 subject")
    _add_estimator_option(p)


def _add_estimator_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--estimator",
        choices=ESTIMATOR_METHODS,
        help="the gait estimator: the paper's, or refined (events timed closer to the "
        "force plate's, firmware_py/core/gait_events_refined.py); default: the "
        "configuration's [estimator] method, paper without one",
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Callable[[argparse.Namespace], int] = args.handler
    try:
        return handler(args)
    except (CliError, ConfigError) as exc:
        print(f"exo {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())

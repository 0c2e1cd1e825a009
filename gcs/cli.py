"""The ``gcs`` command line. Every mistake ends in one line naming what is wrong, exit 2."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gcs._cliutil import (
    EXIT_USAGE,
    Parser,
    UsageError,
    finite_float,
    flag_range,
    progress_printer,
    read_text,
    whole,
)
from gcs._simargs import (
    add_controller_arguments,
    add_sim_arguments,
    add_trajectory_arguments,
    check_feasible,
    mocap_from_args,
    plant_from_args,
    settings_from_args,
    trajectory_args,
)

__all__ = ["main"]


def _sim_parser() -> Parser:
    from gcs.plugins._cli import add_plugin_arguments
    from gcs.sim.scenarios import SCENARIO_NAMES

    p = Parser(prog="gcs sim", description="Fly one of the paper's scenarios headless.")
    p.add_argument("scenario", choices=(*SCENARIO_NAMES, "plugin"))
    add_trajectory_arguments(p)
    add_plugin_arguments(p)
    p.add_argument("--waypoints", help="waypoint file (.toml, .json or .csv)")
    p.add_argument("--plant", choices=("autopilot", "identified", "full"), default=None)
    p.add_argument(
        "--model",
        metavar="FILE.toml",
        help="vehicle model from `gcs identify` (flies the identified plant with it)",
    )
    add_controller_arguments(p)
    add_sim_arguments(p)
    p.add_argument(
        "--eval-from",
        type=finite_float,
        default=0.2,
        help="start of the metrics window, fraction of the run",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--force",
        action="store_true",
        help="fly a trajectory that fails the feasibility check (speed, acceleration, tilt)",
    )
    p.add_argument("--plot", metavar="FILE.png")
    p.add_argument("--csv", metavar="FILE")
    return p


def _waypoint_trajectory(path: str) -> Any:
    from gcs.core.trajectories import parse_waypoints

    suffix = Path(path).suffix.lower().lstrip(".")
    if suffix not in ("toml", "json", "csv"):
        raise UsageError(f"--waypoints {path!r}: the file must end in .toml, .json or .csv")
    return parse_waypoints(read_text(path, "--waypoints"), fmt=suffix)  # type: ignore[arg-type]


def _cmd_sim(argv: Sequence[str]) -> int:
    if argv and argv[0] == "compare":
        return _cmd_compare(argv[1:])
    args = _sim_parser().parse_args(argv)
    from gcs.plugins._cli import choose_plugins
    from gcs.sim.report import summary_table, write_csv, write_plot
    from gcs.sim.runner import Scenario, simulate
    from gcs.sim.scenarios import build_trajectory

    chosen = choose_plugins(args)
    settings = settings_from_args(args)
    knobs = trajectory_args(args)
    if args.scenario == "plugin" or chosen.trajectory is not None:
        if args.scenario != "plugin" or chosen.trajectory is None:
            raise UsageError("--trajectory NAME goes with the scenario plugin (gcs sim plugin)")
        trajectory: Any = chosen.trajectory.trajectory(chosen.of(chosen.trajectory))
    elif args.scenario == "waypoints":
        if not args.waypoints:
            raise UsageError("gcs sim waypoints: needs --waypoints FILE")
        trajectory = _waypoint_trajectory(args.waypoints)
    else:
        if args.waypoints:
            raise UsageError("--waypoints only goes with the waypoints scenario")
        trajectory = build_trajectory(args.scenario, knobs)
    mocap = mocap_from_args(args)
    plant, model = plant_from_args(args)
    check_feasible(trajectory, settings.options.tilt_max_deg, force=args.force)
    if not 0.0 <= args.eval_from < 1.0:
        raise UsageError(f"--eval-from must be in [0, 1), got {args.eval_from:g}")
    controller: Any = args.controller
    if chosen.controller is not None:
        from gcs.core.controller import KernelController

        fallback = KernelController(
            "smc", gains=settings.gains, pid_gains=settings.pid_gains, options=settings.options
        )
        # Ticks back to back: the plugin's own CPU time, not the machine's load, against
        # its budget (the wall clock made a loaded machine swap it for the fallback).
        controller = chosen.controller.controller(
            chosen.of(chosen.controller), fallback=fallback, clock=time.thread_time
        )
    plant_options = [p.plant_option(chosen.of(p)) for p in chosen.plant_options]
    scenario = Scenario(
        name=args.scenario,
        trajectory=trajectory,
        duration=args.duration,
        controller=controller,
        gains=settings.gains,
        pid_gains=settings.pid_gains,
        options=settings.options,
        plant=plant,
        model=model,
        mocap=mocap,
        wind=args.wind,
        seed=args.seed,
        eval_from=args.eval_from,
    )
    progress = progress_printer() if scenario.flight_time > 600 else None
    if plant_options:
        from gcs.plugins import simulate_with_plugins

        result = simulate_with_plugins(scenario, plant_options=plant_options)
    else:
        result = simulate(scenario, progress=progress)
    summary = result.summary()
    guarded = [controller, trajectory, *plant_options]
    faults = [g.fault for g in guarded if getattr(g, "fault", None)]
    if chosen.controller or chosen.trajectory or plant_options:
        summary["plugins"] = {
            "controller": chosen.controller.name if chosen.controller else None,
            "trajectory": chosen.trajectory.name if chosen.trajectory else None,
            "plant_options": [p.name for p in chosen.plant_options],
            "values": chosen.values,
            "faults": faults,
        }
    for fault in faults:
        print(f"gcs: warning: {fault}; the built-in took over", file=sys.stderr)
    if args.scenario == "step":
        summary.update(result.step_response())
    summary["settings"] = scenario.settings()
    if args.csv:
        try:
            write_csv(result, Path(args.csv))
        except OSError as exc:
            raise UsageError(f"--csv {args.csv!r}: cannot write ({exc.strerror})") from None
    if args.plot:
        try:
            write_plot(result, Path(args.plot))
        except OSError as exc:
            raise UsageError(f"--plot {args.plot!r}: cannot write ({exc.strerror})") from None
        # stderr: stdout may be --json's one document.
        print(f"plot written to {Path(args.plot).resolve()}", file=sys.stderr)
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        text = summary_table(summary)
        if "plugins" in summary:
            used = summary["plugins"]
            names = [used["controller"], used["trajectory"], *used["plant_options"]]
            text += "\n  plugins               " + ", ".join(n for n in names if n)
        print(text)
    return 0


def _cmd_plugins(argv: Sequence[str]) -> int:
    p = Parser(prog="gcs plugins", description="The plugins found, their parameters, and problems.")
    p.add_argument("--plugins", action="append", default=[], metavar="DIR")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    from gcs.plugins import discover

    registry = discover(args.plugins)
    found = [plugin.describe() for plugin in registry.plugins.values()]
    if args.json:
        print(json.dumps({"plugins": found, "problems": registry.problems}))
        return 0
    for d in found:
        params = ", ".join(f"{q['name']}={q['default']}" for q in d["params"])
        print(f"{d['kind']:<10} {d['name']:<16} {d['summary']}")
        print(f"{'':<27} {params or '(no parameters)'}  [{d['source']}]")
    for problem in registry.problems:
        print(f"skipped: {problem}")
    return 0


def _cmd_compare(argv: Sequence[str]) -> int:
    p = Parser(prog="gcs sim compare", description="The paper's scenarios under each controller.")
    p.add_argument("--seed", type=whole(0, 2**63 - 1), default=0)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    from gcs.plugins import discover, simulate_with_plugins
    from gcs.sim.compare import GUST, run_compare
    from gcs.sim.report import compare_table

    gust = discover().of("plant").get("gust")  # the checkout's plugins/gust.py
    fly_gust = None
    if gust is not None:
        fly_gust = lambda s: simulate_with_plugins(s, plant_options=[gust.plant_option(GUST)])  # noqa: E731
    rows = run_compare(seed=args.seed, fly_gust=fly_gust)
    if args.json:
        print(json.dumps({"rows": rows}, allow_nan=False))
    else:
        print(compare_table(rows))
    return 0


def _cmd_bench(argv: Sequence[str]) -> int:
    p = Parser(prog="gcs bench", description="Benchmarks that print their figures.")
    p.add_argument(
        "what",
        choices=(
            "core",
            "loop",
            "bus",
            "fuzz",
            "logs",
            "mavlink",
            "ui",
            "soak",
            "mocap",
            "predict",
            "identify",
        ),
    )
    p.add_argument("--json", action="store_true")
    p.add_argument("--quick", action="store_true", help="fewer repetitions (smoke tests)")
    p.add_argument(
        "--seconds",
        type=finite_float,
        default=None,
        help="run length: loop 600 (10 min), bus 5, logs 20 per run (3 rounds x 2 runs)",
    )
    p.add_argument(
        "--rt-priority",
        type=whole(1, 99),
        default=None,
        metavar="N",
        help="loop, logs: run the loop under SCHED_FIFO at priority N",
    )
    p.add_argument(
        "--compare",
        action="store_true",
        help="loop: the normal scheduler, then SCHED_FIFO (priority 10), each for --seconds",
    )
    p.add_argument(
        "--no-interpreted",
        action="store_true",
        help="core: skip the pure-Python (NUMBA_DISABLE_JIT) comparison",
    )
    p.add_argument(
        "--render-hz",
        type=whole(1, 60),
        default=40,
        metavar="HZ",
        help="ui: the page's redraw rate (gcs ui --render-hz; default 40, the product's)",
    )
    p.add_argument(
        "--autopilot",
        choices=("px4", "ardupilot"),
        default="px4",
        help="mavlink: which autopilot the emulator plays",
    )
    p.add_argument(
        "--emulator",
        action="store_true",
        help="predict: through MAVLink, the controller flying gcs vehicle-emulator (--autopilot)",
    )
    p.add_argument(
        "--minutes",
        type=finite_float,
        default=None,
        help="soak: minutes of gain fuzzing after a minute of normal flight (default 10)",
    )
    p.add_argument(
        "--controller",
        default="smc",
        metavar="NAME",
        help="mavlink: the built-in law flown on both plants (smc, smc-i, stsmc, …)",
    )
    args = p.parse_args(argv)
    if args.seconds is not None:
        flag_range("--seconds", args.seconds, 1.0, 86400.0, "s")
    if args.minutes is not None:
        flag_range("--minutes", args.minutes, 0.1, 1440.0, "min")
    figures: dict[str, Any]
    if args.what == "core":
        from gcs.bench.core import bench_core, format_core

        figures = bench_core(quick=args.quick, interpreted=not args.no_interpreted)
        text = format_core(figures)
    elif args.what == "loop":
        from gcs.bench.loop import bench_loop, format_loop

        seconds = args.seconds or (10.0 if args.quick else 600.0)
        if args.compare:
            runs = [bench_loop(seconds=seconds), bench_loop(seconds=seconds, rt_priority=10)]
            figures = {"normal": runs[0], "sched_fifo": runs[1]}
            text = "\n\n".join(format_loop(r) for r in runs)
        else:
            figures = bench_loop(seconds=seconds, rt_priority=args.rt_priority)
            text = format_loop(figures)
    elif args.what == "ui":
        from gcs.bench.ui import bench_ui, format_ui

        figures = bench_ui(
            seconds=args.seconds or (10.0 if args.quick else 30.0), render_hz=args.render_hz
        )
        text = format_ui(figures)
    elif args.what == "logs":
        from gcs.bench.logs import bench_logs, format_logs

        seconds = args.seconds or (3.0 if args.quick else 20.0)
        figures = bench_logs(
            seconds=seconds, rounds=1 if args.quick else 3, rt_priority=args.rt_priority
        )
        text = format_logs(figures)
    elif args.what == "soak":
        from gcs.bench.soak import bench_soak, format_soak

        minutes = args.minutes or (1.0 if args.quick else 10.0)
        figures = bench_soak(minutes=minutes, normal_s=20.0 if args.quick else 60.0)
        text = format_soak(figures)
    elif args.what == "mavlink":
        from gcs.bench.mavlink import bench_mavlink, format_mavlink

        figures = bench_mavlink(
            laps=1 if args.quick else 3,
            autopilot=args.autopilot,
            controller=args.controller,
            forward_s=5.0 if args.quick else 10.0,
        )
        text = format_mavlink(figures)
    elif args.what == "mocap":
        from gcs.bench.mocap import bench_mocap, format_mocap

        figures = bench_mocap(seconds=args.seconds or (3.0 if args.quick else 10.0))
        text = format_mocap(figures)
    elif args.what == "predict":
        from gcs.bench.predict import bench_predict, format_predict

        if args.emulator:
            from gcs.bench.predict_mavlink import bench_predict_mavlink, format_predict_mavlink

            figures = bench_predict_mavlink(
                changes=3 if args.quick else 20, autopilot=args.autopilot
            )
            text = format_predict_mavlink(figures)
        else:
            figures = bench_predict(changes=5 if args.quick else 20)
            text = format_predict(figures)
    elif args.what == "identify":
        from gcs.bench.identify_mavlink import bench_identify_mavlink, format_identify_mavlink

        figures = bench_identify_mavlink(runs=1 if args.quick else 3, autopilot=args.autopilot)
        text = format_identify_mavlink(figures)
    elif args.what == "fuzz":
        from gcs.bench.fuzz import bench_fuzz, format_fuzz

        figures = bench_fuzz(count=500 if args.quick else 10_000)
        text = format_fuzz(figures)
    else:
        from gcs.bench.bus import bench_bus, format_bus

        figures = bench_bus(
            seconds=args.seconds or 5.0,
            queries=100 if args.quick else 500,
            encode_calls=2000 if args.quick else 20000,
        )
        text = format_bus(figures)
    print(json.dumps(figures) if args.json else text)
    return 0


def _cmd_identify(argv: Sequence[str]) -> int:
    from gcs.tune.cli import identify_main

    return identify_main(argv)


def _cmd_tune(argv: Sequence[str]) -> int:
    from gcs.tune.cli import tune_main

    return tune_main(argv)


def _cmd_controller(argv: Sequence[str]) -> int:
    from gcs.controller.cli import main as controller_main

    return controller_main(argv)


def _cmd_vehicle_emulator(argv: Sequence[str]) -> int:
    from gcs.vehicles.cli import main as emulator_main

    return emulator_main(argv)


def _cmd_vehicle(argv: Sequence[str]) -> int:
    from gcs.vehicles.cli import vehicle_main

    return vehicle_main(argv)


def _cmd_ui(argv: Sequence[str]) -> int:
    from gcs.ui.cli import main_ui

    return main_ui(argv)


def _cmd_demo(argv: Sequence[str]) -> int:
    from gcs.ui.cli import main_demo

    return main_demo(argv)


def _cmd_logs(argv: Sequence[str]) -> int:
    from gcs.logs.cli import logs_main

    return logs_main(argv)


def _cmd_lesson(argv: Sequence[str]) -> int:
    from gcs.ui.cli import main_lesson

    return main_lesson(argv)


def _cmd_secure(argv: Sequence[str]) -> int:
    from gcs.secure.cli import main as secure_main

    return secure_main(argv)


def _cmd_mocap(argv: Sequence[str]) -> int:
    from gcs.mocap.cli import main as mocap_main

    return mocap_main(argv)


def _cmd_replay(argv: Sequence[str]) -> int:
    from gcs.logs.cli import replay_main

    return replay_main(argv)


COMMANDS = {
    "sim": _cmd_sim,
    "controller": _cmd_controller,
    "bench": _cmd_bench,
    "ui": _cmd_ui,
    "demo": _cmd_demo,
    "logs": _cmd_logs,
    "replay": _cmd_replay,
    "vehicle-emulator": _cmd_vehicle_emulator,
    "vehicle": _cmd_vehicle,
    "plugins": _cmd_plugins,
    "identify": _cmd_identify,
    "tune": _cmd_tune,
    "lesson": _cmd_lesson,
    "secure": _cmd_secure,
    "mocap": _cmd_mocap,
}
USAGE = """usage: gcs {demo,lesson,ui,sim,controller,vehicle-emulator,vehicle,plugins,bench,logs,
           replay,secure,mocap,identify,tune} ...

  demo [--vehicles N]      sim vehicles and the browser UI (gcs demo --help)
  lesson NAME              the demo, set up for a lesson (gcs lesson --help lists them)
  ui                       the browser ground station for the vehicles on the bus
  sim SCENARIO [options]   fly a scenario headless (gcs sim --help)
  sim compare              the paper's scenarios under each controller
  identify FLIGHT.mcap     fit eqs 12-13 to a flight log; --out a model for --model
                           (docs/tuning.md)
  tune sweep|auto          gain landscape and autotune on the simulator
  controller --vehicle ID  one vehicle's controller process on Zenoh (records flight logs)
  vehicle-emulator --listen URL [--autopilot px4|ardupilot]
                           a MAVLink vehicle on the wire, the paper's model underneath
                           (also gcs vehicle emulate)
  vehicle params --autopilot px4|ardupilot [--out FILE]
                           the autopilot parameters the controller needs, as QGC's
                           .params (PX4) or ArduPilot's .parm
  logs list|summary|export|calibrate
                           flight logs: list a folder, RMSE and gains of a file, CSV,
                           the hover throttle from a logged MAVLink hover
  replay FILE [--speed X]  publish a recorded flight on Zenoh as a replay vehicle
  plugins [--plugins DIR]  the trajectory, controller and plant plugins found
  secure init DIR          roles on the bus: certificates, passwords, one --zenoh file
                           per role (docs/security.md)
  mocap --system S --body NAME=ID
                           motion-capture bridge: Vicon, OptiTrack, Qualisys, VRPN,
                           mock, sim-mock to gcs/ID/mocap (docs/hardware.md)
  bench core|loop|bus|fuzz|logs|mavlink|ui|soak|mocap
                           speed: kernels, the 120 Hz loop, the bus, hostile payloads,
                           recording, the MAVLink setpoint on the wire, the UI, a
                           gain-fuzzed circle (soak), the mocap bridge"""


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``gcs`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE, file=sys.stdout if argv else sys.stderr)
        return 0 if argv else EXIT_USAGE
    command = COMMANDS.get(argv[0])
    try:
        if command is None:
            raise UsageError(f"unknown command {argv[0]!r}; choose from {', '.join(COMMANDS)}")
        return command(argv[1:])
    except (UsageError, ValueError) as exc:
        message = str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__
        print(f"gcs: error: {message}", file=sys.stderr)
        return EXIT_USAGE
    except RuntimeError as exc:  # a benchmark's child process that did not come up, say
        print(f"gcs: error: {str(exc).splitlines()[0] if str(exc) else exc!r}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("gcs: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())

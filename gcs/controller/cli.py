"""``gcs controller``: one vehicle's controller process on Zenoh."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from collections.abc import Sequence
from types import FrameType
from typing import Any

from gcs._cliutil import Parser, UsageError, finite_float, flag_range, whole
from gcs._simargs import (
    add_controller_arguments,
    add_sim_arguments,
    add_trajectory_arguments,
    check_feasible,
    mocap_from_args,
    settings_from_args,
    trajectory_args,
)
from gcs.core.controller import CONTROLLER_KINDS

__all__ = ["DEFAULT_ENDPOINT", "main"]

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def _parser() -> Parser:
    from gcs.sim.scenarios import SCENARIO_NAMES

    p = Parser(prog="gcs controller", description="Run one vehicle's controller on Zenoh.")
    p.add_argument("--vehicle", required=True, metavar="ID", help="vehicle id, [A-Za-z0-9_-]")
    p.add_argument("--plant", choices=("sim", "mavlink"), default="sim")
    _add_mavlink_arguments(p)
    p.add_argument(
        "--plant-model",
        choices=("autopilot", "identified", "full"),
        default=None,
        help="model of the sim plant (default autopilot; identified with --model)",
    )
    p.add_argument(
        "--model",
        metavar="FILE.toml",
        help="vehicle model from `gcs identify` for the sim plant (the identified plant)",
    )
    p.add_argument("--rate", type=finite_float, default=120.0, help="loop rate, Hz")
    add_controller_arguments(p)
    p.add_argument("--zenoh", metavar="FILE.json5", help="a full Zenoh configuration")
    p.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help=f"Zenoh endpoint to listen on (default {DEFAULT_ENDPOINT})",
    )
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT")
    p.add_argument(
        "--insecure",
        action="store_true",
        help="allow a Zenoh endpoint past loopback with no authentication (warns at every start)",
    )
    p.add_argument("--no-bus", action="store_true", help="run without Zenoh (scenarios)")
    p.add_argument("--clock", choices=("real", "sim"), default="real")
    p.add_argument(
        "--rt-priority",
        type=whole(1, 99),
        default=None,
        metavar="N",
        help="run the loop under SCHED_FIFO at priority N (needs root or "
        "CAP_SYS_NICE; falls back to normal with a warning)",
    )
    p.add_argument("--gain-ramp", type=finite_float, default=0.5, help="s")
    p.add_argument(
        "--gain-envelope",
        choices=("on", "off"),
        default="on",
        help="refuse in-flight gain changes that leave an axis unable to hold its reference "
        "(docs/protocol.md); off lets a sim vehicle fly bad gains for teaching, a MAVLink "
        "vehicle keeps it on",
    )
    p.add_argument(
        "--operator-timeout",
        type=finite_float,
        default=None,
        help="s without an operator heartbeat while tracking (0: off; default "
        "3 on the real clock, off on the sim clock)",
    )
    p.add_argument("--operator-action", choices=("hold", "land", "none"), default="hold")
    p.add_argument(
        "--floor-z",
        type=finite_float,
        default=None,
        metavar="M",
        help="height of the floor in the pose's frame, m (a mocap frame whose origin is not "
        "on the floor); without it a MAVLink vehicle must report its landed state to arm",
    )
    add_sim_arguments(p)
    from gcs.plugins._cli import add_plugin_arguments

    add_plugin_arguments(p, trajectory=False)
    p.add_argument(
        "--scenario",
        choices=[n for n in SCENARIO_NAMES if n != "waypoints"],
        help="fly a gcs sim scenario from its start state, then exit",
    )
    add_trajectory_arguments(p)  # --duration: the scenario's length, or when to stop
    p.add_argument(
        "--log-dir",
        metavar="DIR",
        default=None,
        help="folder of the flight logs (default $GCS_LOG_DIR, else "
        "$XDG_DATA_HOME/smc-gcs/logs, i.e. ~/.local/share/smc-gcs/logs)",
    )
    p.add_argument("--no-log", action="store_true", help="do not record flight logs")
    p.add_argument(
        "--allow-no-log",
        action="store_true",
        help="arm even when the flight log cannot be written (refused by default)",
    )
    p.add_argument("--json", action="store_true", help="scenario summary as one JSON object")
    p.add_argument("--force", action="store_true", help="fly an infeasible --scenario")
    return p


def _add_mavlink_arguments(p: Parser) -> None:
    """The MAVLink vehicle, its mocap and the failsafe thresholds (docs/hardware.md)."""
    p.add_argument(
        "--mavlink",
        metavar="URL",
        help="the vehicle link as pymavlink takes it: udpout:HOST:PORT, udpin:HOST:PORT, "
        "tcp:HOST:PORT, /dev/ttyUSB0,921600 (with --plant sim: available to switch to)",
    )
    p.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4")
    p.add_argument(
        "--mocap",
        choices=("sim", "zenoh", "mavlink"),
        default=None,
        help="pose source: sim (the sim plant's), zenoh (gcs/ID/mocap from a bridge) or "
        "mavlink (the vehicle's own); default sim for --plant sim, mavlink for mavlink",
    )
    p.add_argument(
        "--mocap-bridge",
        metavar="ID",
        default=None,
        help="with --mocap zenoh: the bridge id (a pose's source) to trust; poses from any "
        "other are refused with the fault mocap_source (default: the first one accepted)",
    )
    p.add_argument(
        "--hover-throttle",
        type=finite_float,
        default=0.5,
        metavar="F",
        help="normalised thrust that holds m*g, (0.05, 0.95)",
    )
    p.add_argument(
        "--hover-thrust",
        choices=("learn", "fixed"),
        default="fixed",
        help="fixed: keep --hover-throttle (a flight for `gcs logs calibrate`); learn: refine "
        "it in flight (PX4's hover thrust estimator; experimental, docs/hardware.md)",
    )
    p.add_argument(
        "--thrust-exponent",
        type=finite_float,
        default=1.0,
        help="thrust curve: u1/(m g) = (throttle/hover)**exponent, [0.5, 3]",
    )
    p.add_argument(
        "--attitude-sign",
        choices=("normal", "mirrored"),
        default="normal",
        help="roll/pitch command frame of the autopilot (mirrored: docs/paper.md erratum 2)",
    )
    p.add_argument("--sysid", type=whole(1, 255), default=255, help="our MAVLink system id")
    p.add_argument("--compid", type=whole(0, 255), default=190, help="our component id")
    p.add_argument("--target-sysid", type=whole(1, 255), default=1, help="the vehicle's")
    p.add_argument("--target-compid", type=whole(0, 255), default=1, help="its autopilot's")
    p.add_argument(
        "--heartbeat-timeout",
        type=finite_float,
        default=3.0,
        help="vehicle heartbeat silence that is a lost link, s (3 heartbeat periods)",
    )
    p.add_argument(
        "--mavlink-key-file",
        default=None,
        metavar="FILE",
        help="MAVLink 2 signing key shared with the vehicle (64 hex digits or a passphrase)",
    )
    p.add_argument("--battery-cells", type=whole(1, 14), default=3, help="cells of the pack")
    p.add_argument(
        "--battery-warn",
        type=finite_float,
        default=3.5,
        metavar="V",
        help="below this a cell (for 2 s): the fault battery_low, no arming, V",
    )
    p.add_argument(
        "--battery-critical",
        type=finite_float,
        default=3.3,
        metavar="V",
        help="below this a cell (for 2 s): the fault battery_critical, and land, V",
    )
    p.add_argument(
        "--mavlink-forward",
        action="append",
        default=[],
        metavar="URL",
        help="relay the vehicle to another ground station (QGroundControl: "
        "udpout:127.0.0.1:14550), repeatable; its commands are filtered while we fly",
    )
    p.add_argument(
        "--mavlink-forward-allow",
        action="append",
        default=[],
        metavar="NAME",
        help="a message type (PARAM_SET) or command (MAV_CMD_DO_SET_MODE) from the "
        "forwarded ground stations that passes even while we fly, repeatable",
    )
    p.add_argument(
        "--forward-mocap",
        choices=("none", "att_pos_mocap", "vision"),
        default="none",
        help="send each mocap pose to the vehicle's estimator",
    )
    p.add_argument(
        "--mocap-hold",
        type=finite_float,
        default=0.05,
        help="mocap age that starts the level hold at hover thrust, s",
    )
    p.add_argument(
        "--mocap-descent",
        type=finite_float,
        default=0.5,
        help="mocap age that starts the blind controlled descent, s",
    )


def _sim_model(args: Any) -> tuple[Any, Any]:
    """``--plant-model`` and ``--model``, as ``gcs sim``'s ``--plant`` and ``--model``."""
    from gcs._simargs import plant_from_args

    return plant_from_args(argparse.Namespace(plant=args.plant_model, model=args.model))


def _mavlink_config(args: Any) -> Any:
    from gcs.vehicles.mavlink import MavlinkConfig

    if args.plant == "mavlink" and not args.mavlink:
        raise UsageError("--plant mavlink needs --mavlink URL (e.g. udpout:127.0.0.1:14550)")
    if args.mocap == "sim" and args.plant == "mavlink":
        raise UsageError("--mocap sim goes only with --plant sim; use zenoh or mavlink")
    flag_range("--hover-throttle", args.hover_throttle, 0.05, 0.95, "")
    flag_range("--thrust-exponent", args.thrust_exponent, 0.5, 3.0, "")
    flag_range("--heartbeat-timeout", args.heartbeat_timeout, 0.1, 60.0, "s")
    if not args.mavlink:
        if args.mavlink_forward or args.mavlink_forward_allow:
            raise UsageError("--mavlink-forward relays a MAVLink vehicle: needs --mavlink URL")
        return None
    url = args.mavlink
    if not url.startswith(("udpout:", "udpin:", "udp:", "tcp:", "tcpin:", "/dev/", "COM")):
        raise UsageError(
            f"--mavlink {url!r}: must be udpout:HOST:PORT, udpin:HOST:PORT, tcp:HOST:PORT "
            "or a serial device,BAUD"
        )
    if url.startswith(("udp", "tcp")):
        host_port = url.split(":", 1)[1]
        parts = host_port.rsplit(":", 1)
        if len(parts) != 2 or not parts[1].isdigit() or not 1 <= int(parts[1]) <= 65535:
            raise UsageError(f"--mavlink {url!r}: the port must be a number in [1, 65535]")
    key = None
    if args.mavlink_key_file is not None:
        from gcs.vehicles._mav import load_signing_key

        try:
            key = load_signing_key(args.mavlink_key_file)
        except ValueError as exc:
            raise UsageError(f"--mavlink-key-file: {exc}") from None
    from gcs.vehicles.forward import check_allow, check_forward_url

    try:
        for forward in args.mavlink_forward:
            check_forward_url(forward)
        allow = check_allow(args.mavlink_forward_allow)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    from gcs.vehicles.battery import BatteryConfig

    flag_range("--battery-critical", args.battery_critical, 2.5, 4.2, "V")
    flag_range("--battery-warn", args.battery_warn, args.battery_critical, 4.35, "V")
    battery = BatteryConfig(
        cells=args.battery_cells, warn_v=args.battery_warn, critical_v=args.battery_critical
    )
    return MavlinkConfig(
        url=url,
        signing_key=key,
        autopilot=args.autopilot,
        system_id=args.sysid,
        component_id=args.compid,
        target_system=args.target_sysid,
        target_component=args.target_compid,
        heartbeat_timeout_s=args.heartbeat_timeout,
        hover_throttle=args.hover_throttle,
        thrust_exponent=args.thrust_exponent,
        attitude_sign=args.attitude_sign,
        forward_mocap=args.forward_mocap,
        forward=tuple(args.mavlink_forward),
        forward_allow=tuple(sorted(allow)),
        battery=battery,
    )


def _open_session(args: Any) -> Any:
    from gcs.bus.session import BusError, default_config, load_config, open_session

    if args.zenoh and (args.listen or args.connect):
        raise UsageError("--zenoh takes the whole configuration; drop --listen/--connect")
    config = (
        load_config(args.zenoh)
        if args.zenoh
        else default_config(
            listen=args.listen or ([] if args.connect else [DEFAULT_ENDPOINT]),
            connect=args.connect,
        )
    )
    try:
        return open_session(config, insecure=args.insecure)
    except BusError as exc:
        endpoints = ", ".join(args.listen or [DEFAULT_ENDPOINT])
        raise UsageError(f"zenoh: cannot open a session on {endpoints} ({exc})") from None


def _refuse_duplicate(session: Any, vehicle: str, *, wait: bool) -> None:
    """Two controllers with one id would both apply every command: refuse to be the second."""
    from gcs.bus import keys

    try:
        # A fresh session may not have met its peers yet: give it up to a second.
        for _ in range(20 if wait else 0):
            if list(session.info.peers_zid()) or list(session.info.routers_zid()):
                break
            time.sleep(0.05)
        replies = list(session.liveliness().get(keys.alive(vehicle), timeout=0.5))
    except Exception:  # no answer is no duplicate
        return
    if any(r.ok is not None for r in replies):
        raise UsageError(
            f"--vehicle {vehicle}: a controller with this id is already on the Zenoh network"
        )


def _node_config(args: Any) -> Any:
    from gcs.controller.flight import FlightLimits
    from gcs.controller.node import NodeConfig
    from gcs.core.envelope import GainEnvelope
    from gcs.vehicles.failsafe import FailsafeConfig

    mavlink = _mavlink_config(args)
    if mavlink is not None and args.scenario:
        raise UsageError("--scenario flies the sim plant; drop --mavlink")
    flag_range("--mocap-hold", args.mocap_hold, 0.005, 10.0, "s")
    flag_range("--mocap-descent", args.mocap_descent, args.mocap_hold, 60.0, "s")
    failsafe = FailsafeConfig(mocap_hold_s=args.mocap_hold, mocap_descent_s=args.mocap_descent)
    flag_range("--rate", args.rate, 1.0, 1000.0, "Hz")
    if args.floor_z is not None:
        flag_range("--floor-z", args.floor_z, -1000.0, 1000.0, "m")
    flag_range("--gain-ramp", args.gain_ramp, 0.0, 10.0, "s")
    trajectory_args(args)  # checks --height and --duration
    mocap = mocap_from_args(args)
    timeout = args.operator_timeout
    if timeout is None:
        timeout = 3.0 if args.clock == "real" and not args.scenario else 0.0
    flag_range("--operator-timeout", timeout, 0.0, 3600.0, "s")
    settings = settings_from_args(args)
    plant_model, vehicle_model = _sim_model(args)
    return NodeConfig(
        vehicle_id=args.vehicle,
        # A plugin flies through the node's ``law``; the built-in smc is its fallback.
        controller=args.controller if args.controller in CONTROLLER_KINDS else "smc",
        rate_hz=args.rate,
        clock=args.clock,
        plant_model=plant_model,
        plant_vehicle_model=vehicle_model,
        mocap=mocap,
        seed=args.seed,
        wind=args.wind,
        settings=settings,
        gain_ramp_s=args.gain_ramp,
        operator_timeout_s=timeout,
        operator_action=args.operator_action,
        rt_priority=args.rt_priority,
        plant=args.plant,
        mavlink=mavlink,
        mocap_source="zenoh" if args.mocap == "zenoh" else "mavlink",
        mocap_bridge=args.mocap_bridge,
        failsafe=failsafe,
        envelope=GainEnvelope() if args.gain_envelope == "on" else None,
        allow_no_log=args.allow_no_log or args.no_log,  # --no-log: no log asked for
        hover_thrust=args.hover_thrust,
        limits=FlightLimits(floor_z=args.floor_z),
    )


def main(argv: Sequence[str]) -> int:
    """Runs ``gcs controller``; returns the exit status."""
    args = _parser().parse_args(argv)
    from gcs.plugins._cli import choose_plugins

    chosen = choose_plugins(args)  # takes the plugins' --set pairs out of args.set
    if chosen.plant_options and args.plant == "mavlink":
        raise UsageError("--plant-option: a force on the sim plant only, not --plant mavlink")
    config = _node_config(args)
    from gcs.controller._memory import freeze_startup_objects
    from gcs.controller.node import ControllerNode

    # Zenoh's callback threads take the GIL; a short switch interval hands it back to the
    # loop within a millisecond of its deadline instead of Python's default 5 ms.
    sys.setswitchinterval(0.001)
    session = None if args.no_bus else _open_session(args)
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node = None
    recorders: list[Any] = []
    try:
        if session is not None:
            _refuse_duplicate(session, config.vehicle_id, wait=bool(args.connect or args.zenoh))
        node = _plugin_node(ControllerNode, config, session, chosen)
        freeze_startup_objects()
        if args.scenario:
            return _fly_scenario(node, args, stop, recorders)
        recorders.append(_start_recorder(node, args))
        if session is not None and not args.json:
            where = ", ".join(args.listen or args.connect or [DEFAULT_ENDPOINT])
            print(f"gcs controller: vehicle {config.vehicle_id} on {where}", file=sys.stderr)
            if recorders[0] is not None:
                print(
                    f"gcs controller: recording flight logs in {recorders[0].folder}",
                    file=sys.stderr,
                )
        ticks = None if args.duration is None else round(args.duration * config.rate_hz)
        node.run(ticks=ticks, stop=stop)
        return 0
    finally:
        for recorder in recorders:
            if recorder is not None:
                recorder.close()
        if node is not None:
            node.close()
        if session is not None:
            session.close()
        for s, handler in previous.items():
            signal.signal(s, handler)


def _plugin_node(factory: Any, config: Any, session: Any, chosen: Any) -> Any:
    """The node, flying the chosen plugins (if any) behind their guards."""
    from gcs.core.controller import KernelController
    from gcs.plugins._node import PluginWatch

    # A sim clock runs ticks back to back: each plugin step is timed by its own CPU time,
    # since the wall clock there measures the machine's load, not the plugin.
    clock = time.thread_time if config.clock == "sim" else time.perf_counter
    law = None
    if chosen.controller is not None:
        law = chosen.controller.controller(
            chosen.of(chosen.controller), fallback=KernelController("smc"),
            rate_hz=config.rate_hz, clock=clock,
        )  # fmt: skip
    options = [p.plant_option(chosen.of(p)) for p in chosen.plant_options]
    watch = PluginWatch(law=law)
    plugins = chosen.registry.of("controller")

    def make_law(name: str, params: dict[str, Any], fallback: Any) -> Any:
        # check_params turns a JSON list into a vector3's tuple: params go in as they came.
        return plugins[name].controller(
            params, fallback=fallback, rate_hz=config.rate_hz, clock=clock
        )

    plants = chosen.registry.of("plant")

    def make_plant_option(name: str, params: dict[str, Any]) -> Any:
        return plants[name].plant_option(params)

    node = factory(
        config,
        session=session,
        law=law,
        make_trajectory=watch.make_trajectory(chosen.registry),
        make_law=make_law,
        law_catalog=[p.describe() for p in plugins.values()],
        make_plant_option=make_plant_option,
        plant_catalog=[p.describe() for p in plants.values()],
    )
    node.plant_options = [(0.0, option) for option in options]  # their clock: the run's
    if law is not None:
        law.fallback = node.controller  # the one the gain commands and ramps drive
    node.on_tick.insert(0, watch)
    return node


def _start_recorder(node: Any, args: Any) -> Any:
    """Attaches a flight recorder to ``node`` unless ``--no-log``."""
    if args.no_log:
        return None
    from pathlib import Path

    from gcs.logs import FlightRecorder, default_log_dir

    folder = Path(args.log_dir) if args.log_dir else default_log_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--log-dir {str(folder)!r}: cannot create ({exc.strerror})") from None
    if not folder.is_dir():
        raise UsageError(f"--log-dir {str(folder)!r}: not a folder")
    recorder = FlightRecorder(folder)
    recorder.attach(node)
    return recorder


def _fly_scenario(node: Any, args: Any, stop: threading.Event, recorders: list[Any]) -> int:
    from gcs.controller.scenario import fly_scenario
    from gcs.sim.report import summary_table
    from gcs.sim.scenarios import build_trajectory

    trajectory = build_trajectory(args.scenario, trajectory_args(args))
    check_feasible(trajectory, node.settings.options.tilt_max_deg, force=args.force)
    recorders.append(_start_recorder(node, args))  # a refused scenario leaves no file
    result = fly_scenario(node, args.scenario, trajectory, duration=args.duration, stop=stop)
    summary = result.summary()
    summary["settings"] = result.scenario.settings()
    summary["loop"] = {"overruns": node.loop.stats().overruns, "clock": args.clock}
    print(json.dumps(summary, allow_nan=False) if args.json else summary_table(summary))
    return 0

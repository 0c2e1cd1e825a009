"""``gcs ui`` (the browser ground station) and ``gcs demo`` (sim controllers plus the UI)."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from types import FrameType
from typing import Any

from gcs._cliutil import Parser, UsageError, finite_float, flag_range, read_text, whole

__all__ = ["main_demo", "main_lesson", "main_ui"]

DEFAULT_CONTROLLER = "tcp/127.0.0.1:7447"
CONTROLLER_START_S = 90.0  # a first start compiles the kernels (about 20 s here)


def _ui_arguments(p: Parser) -> None:
    p.add_argument(
        "--host", default="127.0.0.1",
        help="interface to serve on (default loopback); any other needs the operator token",
    )  # fmt: skip
    p.add_argument(
        "--operator-token", metavar="TOKEN",
        help="the token a browser gives to command when --host is not loopback "
        "(default: a new one, printed once at start)",
    )  # fmt: skip
    p.add_argument("--port", type=whole(1, 65535), default=8080, help="HTTP port (default 8080)")
    p.add_argument("--presets", metavar="DIR", help="folder of gain presets")
    p.add_argument(
        "--present", action="store_true",
        help="lecture-hall mode: large type, the 3D view first, no waypoint gizmos "
        "(also a toggle in the View tab)",
    )  # fmt: skip
    p.add_argument(
        "--render-hz", type=whole(1, 60), default=40, metavar="HZ",
        help="how often the 3D view and the plots redraw, 1 to 60 (default 40; lower it for "
        "a laptop without a GPU or a slow Wi-Fi link)",
    )  # fmt: skip
    p.add_argument(
        "--plugins", action="append", default=[], metavar="DIR",
        help="a folder of plugin files (plugins/ of the checkout is always read)",
    )  # fmt: skip
    p.add_argument(
        "--model", metavar="FILE.toml",
        help="the vehicle's model (gcs identify --out) that staged gains are predicted on "
        "(default: the paper's eqs 12 and 13)",
    )  # fmt: skip
    p.add_argument(
        "--predict-horizon", type=finite_float, default=10.0, metavar="S",
        help="seconds that staged gains are flown ahead, 0.5 to 120 (default 10)",
    )  # fmt: skip


def _ui_parser() -> Parser:
    p = Parser(
        prog="gcs ui", description="The browser ground station for every vehicle on the bus."
    )
    _ui_arguments(p)
    p.add_argument("--zenoh", metavar="FILE.json5", help="a full Zenoh configuration")
    p.add_argument(
        "--connect", action="append", default=[], metavar="ENDPOINT",
        help=f"Zenoh endpoint of a controller or router (default {DEFAULT_CONTROLLER})",
    )  # fmt: skip
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT")
    p.add_argument(
        "--insecure",
        action="store_true",
        help="allow a Zenoh endpoint past loopback with no authentication (warns at every start)",
    )
    return p


def _stop_on_signals(stop: threading.Event) -> None:
    def handler(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)


def _open_session(
    *,
    zenoh_file: str | None,
    listen: list[str],
    connect: list[str],
    mode: str = "peer",
    insecure: bool = False,
) -> Any:
    from gcs.bus.session import BusError, default_config, load_config, open_session

    if zenoh_file and (listen or connect):
        raise UsageError("--zenoh takes the whole configuration; drop --listen/--connect")
    try:
        if zenoh_file:
            config = load_config(zenoh_file)
        else:
            config = default_config(listen=listen, connect=connect, mode=mode)  # type: ignore[arg-type]
            # A controller may start after the UI, or restart: keep trying to reach it.
            config.insert_json5("connect/exit_on_failure", '{"peer": false, "client": false}')
            config.insert_json5("connect/timeout_ms", '{"peer": -1, "client": -1}')
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    try:
        return open_session(config, insecure=insecure)
    except (BusError, ValueError) as exc:
        raise UsageError(str(exc)) from None


def operator_token(host: str, given: str | None, *, banner: str) -> str | None:
    """The page's operator token: none on loopback (unless given), else the given one or a
    new one, printed once; binding every interface prints a warning."""
    from gcs.ui._door import is_loopback, new_token

    if host in ("0.0.0.0", "::"):
        print(
            f"{banner}: WARNING: --host {host} serves the page on every interface; "
            "anyone who reaches this machine can watch, and command with the token",
            file=sys.stderr,
            flush=True,
        )
    if given is not None or is_loopback(host):
        return given
    token = new_token()
    print(
        f"{banner}: operator token {token} (browsers without it are read-only)",
        file=sys.stderr,
        flush=True,
    )
    return token


def _model(args: Any) -> tuple[Any, str]:
    """The ``--model`` file's vehicle model and how the page names it."""
    from gcs.core.vehicle_model import VehicleModel

    path = getattr(args, "model", None)
    if not path:
        return None, "the paper's model"
    try:
        return VehicleModel.from_toml(read_text(path, "--model")), f"model {Path(path).name}"
    except ValueError as exc:
        raise UsageError(f"--model {path!r}: {exc}") from None


def _serve(session: Any, args: Any, stop: threading.Event, *, banner: str) -> int:
    from gcs.ui.app import GroundStation, PortBusy, UiConfig
    from gcs.ui.gains import default_preset_dir

    model, model_label = _model(args)
    flag_range("--predict-horizon", args.predict_horizon, 0.5, 120.0, "s")
    try:
        config = UiConfig(
            model=model,
            model_label=model_label,
            predict_horizon_s=float(args.predict_horizon),
            operator_token=operator_token(
                args.host, getattr(args, "operator_token", None), banner=banner
            ),
            host=args.host,
            port=args.port,
            preset_dir=Path(args.presets) if args.presets else default_preset_dir(),
            plugin_dirs=tuple(args.plugins),
            lesson=getattr(args, "lesson", None),
            render_hz=float(args.render_hz),
            present=bool(args.present),
        )
        station = GroundStation(session, config=config)
    except (PortBusy, ValueError) as exc:
        raise UsageError(str(exc)) from None
    try:
        station.start()
        print(f"{banner}: open {station.url}", file=sys.stderr, flush=True)
        while not stop.wait(0.5):
            pass
    finally:
        station.close()
    return 0


def main_ui(argv: Sequence[str]) -> int:
    args = _ui_parser().parse_args(argv)
    stop = threading.Event()
    _stop_on_signals(stop)
    connect = args.connect or ([] if args.zenoh or args.listen else [DEFAULT_CONTROLLER])
    session = _open_session(
        zenoh_file=args.zenoh, listen=args.listen, connect=connect, insecure=args.insecure
    )
    try:
        return _serve(session, args, stop, banner="gcs ui")
    finally:
        session.close()


# ---- demo -------------------------------------------------------------------------------
def _demo_parser() -> Parser:
    p = Parser(prog="gcs demo", description="Sim vehicles and the browser UI, on this machine.")
    _ui_arguments(p)
    p.add_argument("--vehicles", type=whole(1, 8), default=None, help="sim vehicles, 1 to 8")
    p.add_argument(
        "--autostart", action="store_true",
        help="arm, take off and fly the circle at once (for a lecture hall)",
    )  # fmt: skip
    p.add_argument(
        "--controller", default="smc", metavar="NAME", help="smc, smc-pid, pid or a plugin's"
    )
    p.add_argument(
        "--mavlink", choices=("px4", "ardupilot"), nargs="?", const="px4", default=None,
        help="hardware mode without hardware: each vehicle is a MAVLink emulator (px4 default)",
    )  # fmt: skip
    p.add_argument(
        "--lesson", metavar="NAME", default=None,
        help="start its vehicles, open the UI on it and set it up (gcs lesson --help)",
    )  # fmt: skip
    return p


def _free_port() -> int:
    from gcs.bus.session import free_tcp_port

    return int(free_tcp_port())


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_port(port: int, proc: subprocess.Popen[bytes], deadline: float) -> None:
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise UsageError(f"gcs demo: a controller exited at start (code {proc.returncode})")
        with socket.socket() as s:
            s.settimeout(0.2)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise UsageError(f"gcs demo: a controller did not listen on port {port} in time")


def _autostart(session: Any, vehicles: list[str], stop: threading.Event) -> None:
    """Arm → takeoff → circle → start on each vehicle (each step waits for its state)."""
    from gcs.ui._bus import BusClient

    bus = BusClient(session, operator="demo-autostart")
    try:
        for i, v in enumerate(vehicles):
            centre = [1.2 * (i % 3) - 1.2 * min(2, len(vehicles) - 1) / 2, 1.2 * (i // 3), 1.0]
            steps: list[tuple[str, dict[str, Any], str | None]] = [
                ("trajectory", {"name": "circle", "params": {"center": centre, "laps": 1}}, None),
                ("arm", {}, None),
                ("takeoff", {"height": 1.0}, "HOVER"),
                ("start", {"repeat": True}, None),  # until stopped
            ]
            for name, body, wait_for in steps:
                reply = bus.command(v, name, body)
                if not reply.ok:
                    print(f"gcs demo: autostart {v} {name}: {reply.error}", file=sys.stderr)
                    break
                deadline = time.monotonic() + 20.0
                while wait_for and not stop.is_set() and time.monotonic() < deadline:
                    feed = bus.vehicles.get(v)
                    if feed and feed.status and feed.status.flight_state == wait_for:
                        break
                    time.sleep(0.05)
    finally:
        bus.close()


def main_demo(argv: Sequence[str]) -> int:
    args = _demo_parser().parse_args(argv)
    lesson = None
    if args.lesson is not None:
        from gcs.lessons import get_lesson

        lesson = get_lesson(args.lesson)
        if args.autostart:
            raise UsageError("--lesson sets its vehicles up itself; drop --autostart")
    if args.vehicles is None:
        args.vehicles = len(lesson.vehicles) if lesson is not None else 1
    stop = threading.Event()
    _stop_on_signals(stop)
    from gcs.ui.app import PortBusy, check_port_free

    try:
        check_port_free(args.host, args.port)
    except PortBusy as exc:
        raise UsageError(str(exc)) from None
    hub_port = _free_port()
    hub = f"tcp/127.0.0.1:{hub_port}"
    # A router, so that a script (or a second UI) that connects to the hub reaches every
    # vehicle through it; controllers only connect, they do not listen.
    session = _open_session(zenoh_file=None, listen=[hub], connect=[], mode="router")
    procs: list[subprocess.Popen[bytes]] = []
    prefix = "mav" if args.mavlink else "sim"
    vehicles = [f"{prefix}{i + 1}" for i in range(args.vehicles)]
    try:
        for i, v in enumerate(vehicles):
            cmd = [sys.executable, "-m", "gcs.cli", "controller", "--vehicle", v,
                   "--connect", hub, "--controller", args.controller]  # fmt: skip
            if args.mavlink:
                # One emulator per vehicle on its own loopback UDP port, flying the
                # paper's autopilot model; the controller commands it over MAVLink.
                udp = _free_udp_port()
                procs.append(
                    subprocess.Popen(
                        [
                            sys.executable,
                            "-m",
                            "gcs.cli",
                            "vehicle-emulator",
                            "--listen",
                            f"udpin:127.0.0.1:{udp}",
                            "--autopilot",
                            args.mavlink,
                        ],
                        stdin=subprocess.DEVNULL,
                    )
                )
                cmd += ["--plant", "mavlink", "--mavlink", f"udpout:127.0.0.1:{udp}",
                        "--autopilot", args.mavlink]  # fmt: skip
            if lesson is not None and i < len(lesson.vehicles):
                # Later options win in argparse; a student's --controller replaces the SMC.
                cmd += lesson.vehicles[i].controller_args(controller=args.controller)
            for folder in args.plugins:
                cmd += ["--plugins", folder]
            procs.append(subprocess.Popen(cmd, stdin=subprocess.DEVNULL))
        kind = f"MAVLink ({args.mavlink} emulator)" if args.mavlink else "sim"
        print(
            f"gcs demo: starting {len(vehicles)} {kind} vehicle(s): {', '.join(vehicles)}",
            file=sys.stderr,
        )
        if args.autostart:
            threading.Thread(
                target=_autostart_when_up, args=(session, vehicles, stop), daemon=True
            ).start()
        if lesson is not None:
            threading.Thread(
                target=_lesson_when_up, args=(session, vehicles, lesson.name, stop), daemon=True
            ).start()
        return _serve(session, args, stop, banner="gcs demo")
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5.0)
        session.close()
        print("gcs demo: stopped", file=sys.stderr)


def _autostart_when_up(session: Any, vehicles: list[str], stop: threading.Event) -> None:
    from gcs.bus import keys

    deadline = time.monotonic() + CONTROLLER_START_S
    while not stop.is_set() and time.monotonic() < deadline:
        up = [v for v in vehicles if list(session.liveliness().get(keys.alive(v), timeout=0.5))]
        if len(up) == len(vehicles):
            _autostart(session, vehicles, stop)
            return
        stop.wait(0.5)
    print("gcs demo: autostart gave up: not every vehicle came up in time", file=sys.stderr)


def _lesson_when_up(session: Any, vehicles: list[str], lesson: str, stop: threading.Event) -> None:
    """Once every vehicle is up, sets the lesson up on each (take-off included)."""
    from gcs.bus import keys
    from gcs.lessons import get_lesson
    from gcs.ui._bus import BusClient
    from gcs.ui.lessons import set_up_lesson

    deadline = time.monotonic() + CONTROLLER_START_S
    while not stop.is_set() and time.monotonic() < deadline:
        up = [v for v in vehicles if list(session.liveliness().get(keys.alive(v), timeout=0.5))]
        if len(up) == len(vehicles):
            break
        stop.wait(0.5)
    else:
        print("gcs lesson: not every vehicle came up in time; press Set up", file=sys.stderr)
        return
    bus = BusClient(session, operator="lesson-setup")
    try:
        for _ in range(100):  # statuses come at 2 Hz: know each state before acting
            if all(bus.vehicles.get(v) and bus.vehicles[v].status for v in vehicles):
                break
            stop.wait(0.1)
        results: dict[str, tuple[bool, str]] = {}
        threads = [
            threading.Thread(
                target=lambda v=v: results.__setitem__(v, set_up_lesson(bus, v, get_lesson(lesson)))
            )
            for v in vehicles
        ]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
        for _v, (ok, text) in sorted(results.items()):
            print(f"gcs lesson: {text}" if ok else f"gcs lesson: refused: {text}", file=sys.stderr)
    finally:
        bus.close()


def _lesson_parser() -> Parser:
    from gcs.lessons import LESSONS

    lines = "\n".join(f"  {n:<12} {lesson.title}" for n, lesson in LESSONS.items())
    p = Parser(
        prog="gcs lesson",
        description=f"The demo, straight into a lesson. Lessons:\n{lines}",
        formatter_class=__import__("argparse").RawDescriptionHelpFormatter,
    )
    p.add_argument("name", metavar="NAME", help=", ".join(LESSONS))
    _ui_arguments(p)
    p.add_argument(
        "--check", action="store_true",
        help="fly the lesson's claim in the simulator and print what it measured (no UI)",
    )  # fmt: skip
    return p


def main_lesson(argv: Sequence[str]) -> int:
    """``gcs lesson NAME``: ``gcs demo --lesson NAME`` (or ``--check`` its claim)."""
    args = _lesson_parser().parse_args(argv)
    from gcs.lessons import check_lesson, get_lesson

    lesson = get_lesson(args.name)
    if args.check:
        finding = check_lesson(lesson.name)
        print(f"{lesson.title}\n  claim: {finding.claim}")
        for key, value in finding.measured.items():
            shown = f"{value:.3f}" if isinstance(value, float) else str(value)
            print(f"  {key:<34} {shown}")
        print(f"  holds: {'yes' if finding.holds else 'NO'}")
        return 0 if finding.holds else 1
    rest = ["--host", args.host, "--port", str(args.port), "--lesson", lesson.name]
    if args.presets:
        rest += ["--presets", args.presets]
    if args.operator_token:
        rest += ["--operator-token", args.operator_token]
    for folder in args.plugins:
        rest += ["--plugins", folder]
    return main_demo(rest)

"""``gcs logs list|summary|export|calibrate`` and ``gcs replay``."""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from typing import Any

from gcs._cliutil import Parser, UsageError, finite_float, flag_range

__all__ = ["logs_main", "replay_main"]


def _warn(line: str | None) -> None:
    if line:
        print(f"gcs: warning: {line}", file=sys.stderr)


def _read(path: str) -> Any:
    from gcs.logs import LogError, read_log

    try:
        log = read_log(path)
    except LogError as exc:
        raise UsageError(str(exc)) from None
    _warn(log.warning)
    return log


def logs_main(argv: Sequence[str]) -> int:
    """Runs ``gcs logs``; returns the exit status."""
    from gcs.logs import default_log_dir

    p = Parser(prog="gcs logs", description="List, summarize and export flight logs.")
    sub = p.add_subparsers(dest="what", required=True, parser_class=Parser)
    ls = sub.add_parser("list", help="the flights in a folder")
    ls.add_argument(
        "folder", nargs="?", default=None, help=f"log folder (default {default_log_dir()})"
    )
    ls.add_argument("--json", action="store_true")
    sm = sub.add_parser("summary", help="RMSE table and gain history of one file")
    sm.add_argument("file")
    sm.add_argument("--json", action="store_true")
    ex = sub.add_parser("export", help="one CSV per channel")
    ex.add_argument("file")
    ex.add_argument("--csv", required=True, metavar="DIR", help="folder for the CSV files")
    cal = sub.add_parser(
        "calibrate", help="the hover throttle of a MAVLink vehicle, from a logged hover"
    )
    cal.add_argument("file")
    cal.add_argument(
        "--settle", type=finite_float, default=1.0, metavar="S",
        help="leave out the first S seconds of each hover (default 1)",
    )  # fmt: skip
    cal.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    from gcs.logs import LogError, export_csv, format_list, format_summary, list_logs, summarize

    if args.what == "list":
        folder = args.folder or str(default_log_dir())
        try:
            rows, warnings = list_logs(folder)
        except LogError as exc:
            raise UsageError(str(exc)) from None
        for line in warnings:
            _warn(line)
        print(json.dumps(rows, allow_nan=False) if args.json else format_list(rows))
        return 0
    if args.what == "calibrate":
        flag_range("--settle", args.settle, 0.0, 60.0, "s")
    log = _read(args.file)
    if args.what == "calibrate":
        import dataclasses

        from gcs.logs import calibrate_hover, format_hover_fit

        try:
            fit = calibrate_hover(log, settle_s=args.settle)
        except LogError as exc:
            raise UsageError(str(exc)) from None
        print(json.dumps(dataclasses.asdict(fit)) if args.json else format_hover_fit(fit))
        return 0
    if args.what == "summary":
        s = summarize(log)
        print(json.dumps(s, allow_nan=False) if args.json else format_summary(s))
        return 0
    try:
        written = export_csv(log, args.csv)
    except OSError as exc:
        raise UsageError(f"--csv {args.csv!r}: cannot write ({exc.strerror})") from None
    for path in written:
        print(path)
    return 0


DEFAULT_PORT = 7447
DEFAULT_ENDPOINT = f"tcp/127.0.0.1:{DEFAULT_PORT}"


def _port_free(port: int) -> bool:
    import socket

    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def replay_main(argv: Sequence[str]) -> int:
    """Runs ``gcs replay``; returns the exit status."""
    p = Parser(
        prog="gcs replay",
        description="Publish a recorded flight on Zenoh as a (replay) vehicle.",
    )
    p.add_argument("file")
    p.add_argument("--speed", type=finite_float, default=1.0, help="playback speed, 0.05-50")
    p.add_argument(
        "--vehicle", metavar="ID", default=None, help="vehicle id (default replay-<recorded id>)"
    )
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT")
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="Zenoh endpoint to connect to (default: listen on tcp/127.0.0.1:7447, where "
        "gcs ui connects, or connect there if a controller already listens on it)",
    )
    p.add_argument("--zenoh", metavar="FILE.json5", help="a full Zenoh configuration")
    p.add_argument(
        "--insecure",
        action="store_true",
        help="allow a Zenoh endpoint past loopback with no authentication (warns at every start)",
    )
    p.add_argument("--paused", action="store_true", help="start paused (resume from the UI)")
    p.add_argument("--once", action="store_true", help="exit at the end instead of waiting")
    args = p.parse_args(argv)
    flag_range("--speed", args.speed, 0.05, 50.0, "x")
    log = _read(args.file)
    from gcs.bus import keys
    from gcs.bus.session import BusError, check_endpoint, default_config, load_config, open_session
    from gcs.logs._replay import Replay, ReplayError, run_replay

    vehicle = args.vehicle or f"replay-{log.vehicle}"[:32]
    try:
        keys.check_vehicle_id(vehicle)
    except ValueError as exc:
        raise UsageError(f"--vehicle: {exc}") from None
    for e in args.listen:
        check_endpoint(e, role="listen endpoint", allow_port_zero=True)
    for e in args.connect:
        check_endpoint(e, role="connect endpoint")
    if args.zenoh and (args.listen or args.connect):
        raise UsageError("--zenoh takes the whole configuration; drop --listen/--connect")
    listen, connect = list(args.listen), list(args.connect)
    if not (listen or connect or args.zenoh):
        # Meet gcs ui with no flags: it connects to 7447. Listen there like a controller,
        # or, when a controller (or router) already does, join it there.
        if _port_free(DEFAULT_PORT):
            listen = [DEFAULT_ENDPOINT]
        else:
            connect = [DEFAULT_ENDPOINT]
    try:
        replay = Replay(log, vehicle=vehicle, speed=args.speed, paused=args.paused)
    except ReplayError as exc:
        raise UsageError(str(exc)) from None
    try:
        config = (
            load_config(args.zenoh)
            if args.zenoh
            else default_config(listen=listen, connect=connect)
        )
        session = open_session(config, insecure=args.insecure)
    except BusError as exc:
        raise UsageError(f"zenoh: cannot open a session ({exc})") from None
    try:
        where = f"listening on {listen[0]}" if listen else f"connected to {connect[0]}"
        print(
            f"gcs replay: {log.path.name} as vehicle {vehicle}, "
            f"{replay.t_end - replay.t_start:.1f} s at {args.speed:g}x"
            + ("" if args.zenoh else f", {where}"),
            file=sys.stderr,
        )
        run_replay(replay, session, once=args.once)
    finally:
        session.close()  # type: ignore[no-untyped-call]
    return 0

"""``gcs mocap``: the bridge's command line (every mistake is one line naming the flag)."""

from __future__ import annotations

import ipaddress
import math
import sys
import tomllib
from collections.abc import Sequence
from typing import Any

from gcs._cliutil import Parser, UsageError, finite_float, flag_range, read_text, vector3
from gcs.mocap._convention import AXES, UNITS, BodyOffset, Convention
from gcs.mocap.bridge import SYSTEMS, BridgeConfig

__all__ = ["config_from_args", "main"]

_PORTS = ("optitrack", "qualisys")


def _parser() -> Parser:
    p = Parser(
        prog="gcs mocap",
        description="Publish rigid bodies from a motion-capture system on gcs/ID/mocap.",
    )
    p.add_argument("--system", choices=tuple(SYSTEMS), help="default mock")
    p.add_argument("--host", help="the mocap server's host name or address (default localhost)")
    p.add_argument(
        "--port", type=int, help="optitrack: NatNet command port (1510); qualisys: 22222"
    )
    p.add_argument(
        "--interface",
        metavar="ADDR",
        help="optitrack multicast: this machine's IPv4 address facing Motive (default any)",
    )
    p.add_argument("--body", action="append", default=[], metavar="NAME=VEHICLE", help="repeatable")
    p.add_argument("--config", metavar="FILE.toml", help="system, bodies, axes, units, offsets")
    p.add_argument("--bridge-id", help="the source of every pose (default mocap-1)")
    p.add_argument("--axes", choices=AXES, help="the system's world frame (default per system)")
    p.add_argument("--unit", choices=UNITS, help="the system's position unit")
    p.add_argument("--rate", type=finite_float, help="mock/sim-mock frame rate, 1-1000 Hz")
    p.add_argument("--radius", type=finite_float, help="sim-mock circle radius, 0-5 m (0: hover)")
    p.add_argument("--period", type=finite_float, help="sim-mock lap, 1-600 s")
    p.add_argument("--center", type=vector3, metavar="X,Y,Z", help="sim-mock centre, m")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT")
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="Zenoh endpoint (default tcp/127.0.0.1:7447, where gcs controller listens)",
    )
    p.add_argument("--zenoh", metavar="FILE.json5", help="a full Zenoh configuration")
    p.add_argument("--insecure", action="store_true", help="allow an unauthenticated endpoint")
    p.add_argument("--frames", type=int, help="stop after this many frames (tests)")
    return p


def _table(doc: dict[str, Any], name: str) -> dict[str, Any]:
    value = doc.get(name, {})
    if not isinstance(value, dict):
        raise UsageError(f"--config: [{name}] must be a table")
    return value


def _number(where: str, value: Any, lo: float, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not lo <= value <= hi:
        raise UsageError(f"--config: {where} must be a number in [{lo:g}, {hi:g}], got {value!r}")
    return float(value)


def config_from_args(argv: Sequence[str]) -> tuple[BridgeConfig, Any]:
    """The bridge configuration and the parsed arguments (flags override the TOML).

    The TOML::

        system = "optitrack"
        host = "192.168.1.10"
        port = 1510            # optitrack: NatNet command port; qualisys: 22222
        interface = "192.168.1.20"  # optitrack multicast: our address facing Motive
        bridge_id = "motive-1"
        axes = "y-up"          # else the system's default
        unit = "m"
        [bodies]
        cf1 = "qd1"            # rigid body name = vehicle id
        [offsets.cf1]
        pos = [0.0, 0.0, -0.03]  # the vehicle's centre in the body frame, m
        yaw_deg = 90.0

    Raises:
        UsageError: One line naming the flag or the TOML field.
    """
    args = _parser().parse_args(argv)
    doc: dict[str, Any] = {}
    if args.config:
        try:
            doc = tomllib.loads(read_text(args.config, "--config"))
        except tomllib.TOMLDecodeError as exc:
            raise UsageError(f"--config {args.config!r}: {exc}") from None
    system = args.system or doc.get("system", "mock")
    if system not in SYSTEMS:
        raise UsageError(f"--config: system must be one of {', '.join(SYSTEMS)}, got {system!r}")
    base = SYSTEMS[system]
    axes = args.axes or doc.get("axes", base.axes)
    unit = args.unit or doc.get("unit", base.unit)
    try:
        convention = Convention(axes=axes, unit=unit)
    except ValueError as exc:
        raise UsageError(f"--config: {exc}") from None
    bodies: dict[str, str] = {}
    for name, vehicle in _table(doc, "bodies").items():
        bodies[str(name)] = str(vehicle)
    for item in args.body:
        name, sep, vehicle = item.partition("=")
        if not sep or not name or not vehicle:
            raise UsageError(f"--body must look like NAME=VEHICLE, got {item!r}")
        bodies[name] = vehicle
    if not bodies:
        raise UsageError("--body: give at least one NAME=VEHICLE (or [bodies] in --config)")
    from gcs.bus import keys

    for name, vehicle in bodies.items():
        try:
            keys.check_vehicle_id(vehicle)
        except ValueError as exc:
            raise UsageError(f"--body {name}={vehicle}: {exc}") from None
    offsets: dict[str, BodyOffset] = {}
    for name, table in _table(doc, "offsets").items():
        if name not in bodies:
            raise UsageError(f"--config: [offsets.{name}] names no body")
        if not isinstance(table, dict):
            raise UsageError(f"--config: [offsets.{name}] must be a table")
        pos = table.get("pos", [0.0, 0.0, 0.0])
        if not isinstance(pos, list) or len(pos) != 3:
            raise UsageError(f"--config: offsets.{name}.pos must be [x, y, z] in m")
        xyz = tuple(_number(f"offsets.{name}.pos", v, -10.0, 10.0) for v in pos)
        yaw = _number(f"offsets.{name}.yaw_deg", table.get("yaw_deg", 0.0), -360.0, 360.0)
        offsets[name] = BodyOffset(pos=(xyz[0], xyz[1], xyz[2]), yaw=math.radians(yaw))
    bridge_id = args.bridge_id or str(doc.get("bridge_id", "mocap-1"))
    try:
        keys.check_vehicle_id(bridge_id)
    except ValueError as exc:
        raise UsageError(f"--bridge-id: {exc}".replace("vehicle id", "bridge id")) from None
    rate = args.rate if args.rate is not None else _number("rate", doc.get("rate", 120.0), 1, 1000)
    flag_range("--rate", rate, 1.0, 1000.0, "Hz")
    radius = args.radius if args.radius is not None else doc.get("radius", 0.0)
    flag_range("--radius", _number("radius", radius, -1e9, 1e9), 0.0, 5.0, "m")
    period = args.period if args.period is not None else doc.get("period", 20.0)
    flag_range("--period", _number("period", period, -1e9, 1e9), 1.0, 600.0, "s")
    center = args.center or tuple(doc.get("center", (0.0, 0.0, 1.0)))
    if len(center) != 3 or not all(abs(_number("center", c, -1e9, 1e9)) <= 50 for c in center):
        raise UsageError(f"--center must be X,Y,Z within 50 m, got {center!r}")
    port = args.port if args.port is not None else doc.get("port")
    if port is not None:
        if system not in _PORTS:
            raise UsageError(f"--port goes with --system {' or '.join(_PORTS)}, not {system}")
        flag_range("--port", _number("port", port, -1e9, 1e9), 1, 65535, "")
        if port != int(port):
            raise UsageError(f"--port must be a whole number, got {port!r}")
    interface = args.interface or doc.get("interface")
    if interface is not None:
        if system != "optitrack":
            raise UsageError(f"--interface goes with --system optitrack, not {system}")
        try:
            ipaddress.IPv4Address(str(interface))
        except ValueError:
            raise UsageError(f"--interface must be an IPv4 address, got {interface!r}") from None
    if args.frames is not None and args.frames < 1:
        raise UsageError(f"--frames must be at least 1, got {args.frames}")
    config = BridgeConfig(
        system=system,
        host=args.host or str(doc.get("host", "localhost")),
        bodies=bodies,
        convention=convention,
        offsets=offsets,
        port=None if port is None else int(port),
        interface=None if interface is None else str(interface),
        bridge_id=bridge_id,
        rate_hz=rate,
        radius=float(radius),
        period=float(period),
        center=(float(center[0]), float(center[1]), float(center[2])),
    )
    return config, args


def main(argv: Sequence[str]) -> int:
    """``gcs mocap``."""
    config, args = config_from_args(argv)
    from gcs.bus.session import BusError, check_endpoint, default_config, load_config, open_session
    from gcs.mocap.bridge import run

    for e in args.listen:
        check_endpoint(e, role="listen endpoint", allow_port_zero=True)
    for e in args.connect:
        check_endpoint(e, role="connect endpoint")
    if args.zenoh and (args.listen or args.connect):
        raise UsageError("--zenoh takes the whole configuration; drop --listen/--connect")
    connect = args.connect or ([] if args.listen else ["tcp/127.0.0.1:7447"])
    try:
        zcfg = (
            load_config(args.zenoh)
            if args.zenoh
            else default_config(listen=args.listen, connect=connect)
        )
        session = open_session(zcfg, insecure=args.insecure)
    except BusError as exc:
        raise UsageError(f"zenoh: cannot open a session ({exc})") from None
    try:
        pairs = ", ".join(f"{b}->{v}" for b, v in config.bodies.items())
        print(f"gcs mocap: {config.system} as {config.bridge_id}: {pairs}", file=sys.stderr)
        bridge = run(config, session, max_frames=args.frames)
        print(bridge.status().decode(), file=sys.stderr)
    finally:
        session.close()  # type: ignore[no-untyped-call]
    return 0

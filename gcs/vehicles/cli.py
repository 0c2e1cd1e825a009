"""``gcs vehicle-emulator`` (``gcs vehicle emulate``): a MAVLink vehicle (PX4 or ArduPilot on
the wire) with no hardware; ``gcs vehicle params``: the parameter file each autopilot needs."""

from __future__ import annotations

import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from types import FrameType

from gcs._cliutil import (
    Parser,
    UsageError,
    finite_float,
    flag_range,
    read_text,
    resolve_preset,
    vector3,
    whole,
)

__all__ = ["main", "params_main", "vehicle_main"]


def _parser() -> Parser:
    p = Parser(
        prog="gcs vehicle-emulator",
        description="Behave on the wire like a PX4 or ArduPilot quadrotor; fly the paper's "
        "autopilot model underneath.",
    )
    p.add_argument(
        "--listen",
        required=True,
        metavar="URL",
        help="where to listen, as pymavlink takes it (udpin:127.0.0.1:14550)",
    )
    p.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4")
    p.add_argument("--sysid", type=whole(1, 255), default=1, help="the vehicle's system id")
    p.add_argument("--compid", type=whole(1, 255), default=1, help="its autopilot's component id")
    p.add_argument("--rate", type=finite_float, default=120.0, help="physics and pose rate, Hz")
    p.add_argument(
        "--hover-throttle",
        type=finite_float,
        default=0.5,
        help="normalised thrust that holds m*g on this vehicle",
    )
    p.add_argument(
        "--mirrored", action="store_true", help="mirrored roll/pitch command frame (erratum 2)"
    )
    p.add_argument("--noise-mm", type=finite_float, default=0.3, help="pose noise σ, mm")
    p.add_argument("--noise-mrad", type=finite_float, default=0.3, help="angle noise σ, mrad")
    p.add_argument("--seed", type=whole(0, 2**63 - 1), default=0)
    p.add_argument("--wind", type=vector3, default=(0.0, 0.0, 0.0), metavar="X,Y,Z", help="N")
    p.add_argument("--no-odometry", action="store_true", help="do not stream ODOMETRY")
    p.add_argument(
        "--no-message-interval",
        action="store_true",
        help="refuse SET_MESSAGE_INTERVAL, as old firmware (ArduPilot then streams only "
        "what REQUEST_DATA_STREAM turns on)",
    )
    p.add_argument(
        "--spool-up",
        type=finite_float,
        default=2.5,
        help="ArduPilot's motor spool-up after arming, s",
    )
    p.add_argument(
        "--key-file",
        default=None,
        metavar="FILE",
        help="MAVLink 2 signing key (64 hex digits or a passphrase): take only signed messages",
    )
    p.add_argument(
        "--ground-z",
        type=finite_float,
        default=0.0,
        metavar="M",
        help="height of the ground in the frame of the poses it sends (ENU, m): an estimator "
        "whose origin is not on the ground (PX4 SIH: 0.55 m on one boot)",
    )
    p.add_argument(
        "--pose-max-hz",
        type=finite_float,
        default=None,
        metavar="HZ",
        help="stream the pose (ATTITUDE, LOCAL_POSITION_NED, ODOMETRY) at most this fast, "
        "whatever is asked (a link that cannot go faster)",
    )
    p.add_argument(
        "--pose-jitter-ms",
        type=finite_float,
        default=0.0,
        metavar="MS",
        help="delay each pose message by a random 0..MS ms on its way out (a busy machine)",
    )
    p.add_argument("--battery-cells", type=whole(1, 14), default=3, help="cells of its pack")
    p.add_argument(
        "--battery-start",
        type=finite_float,
        default=4.2,
        metavar="V",
        help="cell voltage at start, V (4.2: full)",
    )
    p.add_argument(
        "--battery-drain",
        type=finite_float,
        default=0.0,
        metavar="V_PER_MIN",
        help="a cell drains this fast while armed, V/min (0: never)",
    )
    p.add_argument(
        "--estimator-fault",
        choices=("none", "attitude", "velocity", "compass", "position", "uninitialised"),
        default="none",
        help="break its EKF report: attitude (flag lost: bad), velocity (test ratio 1.3: "
        "bad), compass (ratio 0.6: degraded), position (no vision: constant-position mode), "
        "uninitialised (bad)",
    )
    p.add_argument(
        "--estimator-fault-s",
        type=finite_float,
        default=0.0,
        metavar="S",
        help="the EKF recovers this long after a ground station is first heard, 0-3600 s "
        "(default 0: the fault stays)",
    )
    p.add_argument(
        "--gps", action="store_true", help="a GPS is fitted (GPS_RAW_INT, 3D fix, 12 satellites)"
    )
    p.add_argument("--rc", action="store_true", help="an RC receiver is fitted (RC_CHANNELS)")
    p.add_argument(
        "--model",
        default=None,
        metavar="FILE.toml",
        help="fly this vehicle model (gcs identify's format, or a shipped preset's name) "
        "instead of the paper's autopilot model",
    )
    p.add_argument("--duration", type=finite_float, default=None, help="stop after S seconds")
    return p


def main(argv: Sequence[str]) -> int:
    """Runs ``gcs vehicle-emulator``; returns the exit status."""
    args = _parser().parse_args(argv)
    if not args.listen.startswith(("udpin:", "udpout:", "udp:", "tcpin:", "tcp:")):
        raise UsageError(f"--listen {args.listen!r}: must be udpin:HOST:PORT (or udpout/tcpin)")
    flag_range("--rate", args.rate, 10.0, 1000.0, "Hz")
    flag_range("--hover-throttle", args.hover_throttle, 0.05, 0.95, "")
    flag_range("--estimator-fault-s", args.estimator_fault_s, 0.0, 3600.0, "s")
    flag_range("--noise-mm", args.noise_mm, 0.0, 100.0, "mm")
    flag_range("--noise-mrad", args.noise_mrad, 0.0, 100.0, "mrad")
    flag_range("--spool-up", args.spool_up, 0.0, 10.0, "s")
    flag_range("--ground-z", args.ground_z, -100.0, 100.0, "m")
    if args.pose_max_hz is not None:
        flag_range("--pose-max-hz", args.pose_max_hz, 1.0, 1000.0, "Hz")
    flag_range("--pose-jitter-ms", args.pose_jitter_ms, 0.0, 500.0, "ms")
    flag_range("--battery-start", args.battery_start, 3.0, 4.35, "V")
    flag_range("--battery-drain", args.battery_drain, 0.0, 60.0, "V/min")
    if args.duration is not None:
        flag_range("--duration", args.duration, 0.1, 86400.0, "s")
    model = None
    if args.model is not None:
        from gcs.core.vehicle_model import VehicleModel

        try:
            text = read_text(resolve_preset(args.model, "model"), "--model")
            model = VehicleModel.from_toml(text)
        except ValueError as exc:
            raise UsageError(f"--model {args.model!r}: {exc}") from None
    from gcs.vehicles._mav import load_signing_key
    from gcs.vehicles.emulator import EmulatorConfig, VehicleEmulator

    try:
        key = None if args.key_file is None else load_signing_key(args.key_file)
    except ValueError as exc:
        raise UsageError(f"--key-file: {exc}") from None

    config = EmulatorConfig(
        listen=args.listen,
        autopilot=args.autopilot,
        system_id=args.sysid,
        component_id=args.compid,
        rate_hz=args.rate,
        hover_throttle=args.hover_throttle,
        mirrored=args.mirrored,
        noise_mm=args.noise_mm,
        noise_mrad=args.noise_mrad,
        seed=args.seed,
        wind=args.wind,
        odometry=not args.no_odometry,
        message_interval=not args.no_message_interval,
        spool_up_s=args.spool_up,
        ground_z=args.ground_z,
        pose_max_hz=args.pose_max_hz,
        pose_jitter_ms=args.pose_jitter_ms,
        signing_key=key,
        battery_cells=args.battery_cells,
        battery_start_v=args.battery_start,
        battery_drain_v_per_min=args.battery_drain,
        estimator_fault=args.estimator_fault,
        estimator_fault_s=args.estimator_fault_s,
        gps=args.gps,
        rc=args.rc,
        model=model,
    )
    try:
        emulator = VehicleEmulator(config)
    except OSError as exc:
        raise UsageError(f"--listen {args.listen!r}: cannot open ({exc.strerror})") from None

    def on_stop(signum: int, frame: FrameType | None) -> None:
        emulator.stop()

    def on_pose(signum: int, frame: FrameType | None) -> None:
        emulator.pose_on = signum == signal.SIGUSR2

    handlers = {
        signal.SIGINT: on_stop,
        signal.SIGTERM: on_stop,
        signal.SIGUSR1: on_pose,
        signal.SIGUSR2: on_pose,
    }
    previous = {s: signal.signal(s, h) for s, h in handlers.items()}
    print(
        f"gcs vehicle-emulator: {args.autopilot} vehicle {args.sysid} on {args.listen}",
        file=sys.stderr,
        flush=True,
    )
    try:
        emulator.run(duration=args.duration)
    finally:
        emulator.close()
        # What it took in, for whoever ran it (tests read this line).
        print(
            f"gcs vehicle-emulator: setpoints {emulator.setpoints} mocap_rx {emulator.mocap_rx} "
            f"bad_rx {emulator.bad_rx} foreign_rx {emulator.foreign_rx} "
            f"bad_signature {emulator.bad_signature} forwarded {emulator.forwarded}",
            file=sys.stderr,
            flush=True,
        )
        for s, h in previous.items():
            signal.signal(s, h)
    return 0


def _params_parser() -> Parser:
    p = Parser(
        prog="gcs vehicle params",
        description="Print the autopilot parameters the controller needs, in the autopilot's "
        "own file format: QGroundControl's .params (PX4) or ArduPilot's .parm.",
    )
    p.add_argument("--autopilot", choices=("px4", "ardupilot"), required=True)
    p.add_argument("--out", metavar="FILE", default=None, help="write FILE instead of stdout")
    p.add_argument(
        "--fuse-mocap",
        action="store_true",
        help="add the estimator settings that fuse the mocap of --forward-mocap",
    )
    p.add_argument("--sysid", type=whole(1, 255), default=1, help="the vehicle's system id")
    p.add_argument("--compid", type=whole(1, 255), default=1, help="its autopilot's component id")
    return p


def params_main(argv: Sequence[str]) -> int:
    """Runs ``gcs vehicle params``; returns the exit status."""
    args = _params_parser().parse_args(argv)
    from gcs.vehicles.paramfile import format_ardupilot_parm, format_qgc_params, parameter_set

    entries = parameter_set(args.autopilot, fuse_mocap=args.fuse_mocap)
    if args.autopilot == "px4":
        text = format_qgc_params(entries, system_id=args.sysid, component_id=args.compid)
    else:
        text = format_ardupilot_parm(entries)
    if args.out is None:
        sys.stdout.write(text)
        return 0
    want = ".params" if args.autopilot == "px4" else ".parm"
    if Path(args.out).suffix not in (want, ".param"):
        raise UsageError(f"--out {args.out!r}: a {args.autopilot} parameter file ends in {want}")
    try:
        Path(args.out).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"--out {args.out!r}: cannot write ({exc.strerror})") from None
    print(f"gcs vehicle params: {len(entries)} parameters in {args.out}", file=sys.stderr)
    return 0


def vehicle_main(argv: Sequence[str]) -> int:
    """Runs ``gcs vehicle params|emulate``; returns the exit status."""
    commands = {"params": params_main, "emulate": main}
    if not argv or argv[0] not in commands:
        got = repr(argv[0]) if argv else "nothing"
        raise UsageError(f"gcs vehicle: choose params or emulate, got {got}")
    return commands[argv[0]](argv[1:])

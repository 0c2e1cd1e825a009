"""``gcs identify`` and ``gcs tune``: one-line errors (exit 2), as every ``gcs`` command."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from gcs._cliutil import Parser, UsageError, finite_float, flag_range, progress_printer, whole
from gcs.core.identify import HIGHPASS_HZ

__all__ = ["identify_main", "tune_main"]


def _identify_parser() -> Parser:
    p = Parser(
        prog="gcs identify",
        description="Fit the paper's model structure (eq 13 attitude, eq 12 translation) to a "
        "flight log; write a model that `gcs sim --model` flies.",
    )
    p.add_argument("log", metavar="FLIGHT.mcap")
    p.add_argument("--out", metavar="vehicle.toml", help="write the identified model here")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--max-delay",
        type=whole(0, 24),
        default=12,
        metavar="TICKS",
        help="longest command delay tried, ticks [0, 24] (default 12)",
    )
    p.add_argument(
        "--highpass",
        type=finite_float,
        default=HIGHPASS_HZ,
        metavar="HZ",
        help="corner of the attitude residual's high-pass, Hz [0, 5] (default "
        f"{HIGHPASS_HZ:g}; 0: none): an autopilot's slow attitude-estimate drift is left out",
    )
    p.add_argument(
        "--thrust-exponent",
        default="1",
        metavar="E|fit",
        help="MAVLink logs: the thrust curve's exponent, held fixed in the thrust-map fit, "
        "[0.5, 3] (default 1: the autopilot linearises thrust), or 'fit' to fit it (needs a "
        "flight that spans a wide throttle range)",
    )
    return p


def _thrust_exponent(text: str) -> float | None:
    if text == "fit":
        return None
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0.5 <= value <= 3.0:
        raise UsageError(f"--thrust-exponent must be a number in [0.5, 3] or fit, got {text!r}")
    return value


def identify_main(argv: Sequence[str]) -> int:
    """``gcs identify FLIGHT.mcap [--out vehicle.toml] [--json] [--max-delay N]``."""
    args = _identify_parser().parse_args(argv)
    flag_range("--highpass", args.highpass, 0.0, 5.0, "Hz")
    exponent = _thrust_exponent(args.thrust_exponent)
    from gcs.core.identify import identify
    from gcs.tune._logdata import flight_data_from_log
    from gcs.tune._report import identification_table

    data, warning = flight_data_from_log(args.log)
    if warning:
        print(f"gcs: warning: {warning}", file=sys.stderr)
    result = identify(
        data, max_delay=args.max_delay, highpass_hz=args.highpass, thrust_exponent=exponent
    )
    if args.out:
        header = (
            f"Vehicle model identified by `gcs identify` from {Path(args.log).name}\n"
            f"({data.pose.shape[0]} ticks). Fly it: gcs sim SCENARIO --model FILE\n"
            f"R2 (attitude high-passed at {args.highpass:g} Hz): roll {result.roll.r2:.4f}, "
            f"pitch {result.pitch.r2:.4f}, "
            f"x {result.x.r2:.4f}, y {result.y.r2:.4f}"
        )
        try:
            Path(args.out).write_text(result.model.to_toml(header=header), encoding="utf-8")
        except OSError as exc:
            raise UsageError(f"--out {args.out!r}: cannot write ({exc.strerror})") from None
        print(f"model written to {Path(args.out).resolve()}", file=sys.stderr)
    if args.json:
        print(json.dumps(result.as_dict(), allow_nan=False))
    else:
        print(identification_table(result, source=str(args.log)))
    return 0


def _sweep_parser() -> Parser:
    from gcs.tune.sweep import SWEEP_SCENARIOS

    p = Parser(
        prog="gcs tune sweep",
        description="Fly a grid of two gains on the simulator; CSV and heatmaps per cell.",
    )
    p.add_argument("--x", required=True, metavar="NAME:LO:HI:N", help="e.g. lambda_x:1:6:11")
    p.add_argument("--y", required=True, metavar="NAME:LO:HI:N", help="second gain")
    p.add_argument("--scenario", required=True, choices=SWEEP_SCENARIOS)
    p.add_argument("--model", metavar="FILE.toml", help="vehicle model from `gcs identify`")
    p.add_argument("--seed", type=whole(0, 2**63 - 1), default=0, help="first noise seed")
    p.add_argument("--seeds", type=whole(1, 100), default=1, help="seeds per cell [1, 100] (mean)")
    p.add_argument("--workers", type=whole(1, 256), default=None, help="local workers (all cores)")
    p.add_argument(
        "--dask", metavar="ADDRESS",
        help="fly on a Dask cluster (tcp://HOST:8786; the dask extra) instead of locally",
    )  # fmt: skip
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="fixed gain")
    p.add_argument("--gains", metavar="FILE.toml", help="base gains and options from TOML")
    p.add_argument("--csv", metavar="FILE", help="one row per cell")
    p.add_argument("--png", metavar="FILE.png", help="heatmaps (needs matplotlib: the plot extra)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    return p


def sweep_main(argv: Sequence[str]) -> int:
    """``gcs tune sweep --x NAME:LO:HI:N --y NAME:LO:HI:N --scenario NAME ...``."""
    args = _sweep_parser().parse_args(argv)
    from gcs._simargs import plant_from_args, settings_from_args
    from gcs.tune.sweep import format_sweep, parse_axis, run_sweep, write_csv, write_png

    x = parse_axis("--x", args.x)
    y = parse_axis("--y", args.y)
    if args.png:  # before flying: a missing extra should not cost the whole sweep
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise UsageError("--png needs matplotlib: pip install 'smc-gcs[plot]'") from None
    _, model = plant_from_args(argparse.Namespace(plant=None, model=args.model))
    base = settings_from_args(args)
    from gcs.tune._executor import executor_for

    with executor_for(dask=args.dask, workers=args.workers) as (pool, workers):
        result = run_sweep(
            x=x,
            y=y,
            scenario=args.scenario,
            model=model,
            seed=args.seed,
            seeds=args.seeds,
            base=base,
            workers=workers,
            # Local: run_sweep's own pool (threads for the batched kernel, no process start).
            executor=pool if args.dask else None,
            progress=progress_printer(),
        )
    if result.note:
        print(f"gcs: note: {result.note}", file=sys.stderr)
    if args.csv:
        try:
            write_csv(result, Path(args.csv))
        except OSError as exc:
            raise UsageError(f"--csv {args.csv!r}: cannot write ({exc.strerror})") from None
    if args.png:
        current = {**base.gains.as_dict(), **base.pid_gains.as_dict()}
        try:
            write_png(result, Path(args.png), current=current)
        except OSError as exc:
            raise UsageError(f"--png {args.png!r}: cannot write ({exc.strerror})") from None
        print(f"heatmaps written to {Path(args.png).resolve()}", file=sys.stderr)
    if args.json:
        print(
            json.dumps(
                {
                    "rows": result.rows,
                    "best": result.best(),
                    "sim_seconds": result.sim_seconds,
                    "wall_seconds": result.wall_seconds,
                    "workers": result.workers,
                    "engine": result.engine,
                    "batch_size": result.batch_size,
                    "vehicle_seconds_per_second": result.vehicle_seconds_per_second,
                },
                allow_nan=False,
            )
        )
    else:
        print(format_sweep(result))
    return 0


def tune_main(argv: Sequence[str]) -> int:
    """``gcs tune sweep|auto ...``."""
    if argv and argv[0] == "sweep":
        return sweep_main(argv[1:])
    if argv and argv[0] == "auto":
        from gcs.tune.auto import auto_main

        return auto_main(argv[1:])
    raise UsageError("gcs tune: choose sweep or auto (gcs tune sweep --help)")

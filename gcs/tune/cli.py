"""``gcs identify`` and ``gcs tune``: one-line errors (exit 2), as every ``gcs`` command."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from gcs._cliutil import Parser, UsageError, whole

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
    return p


def identify_main(argv: Sequence[str]) -> int:
    """``gcs identify FLIGHT.mcap [--out vehicle.toml] [--json] [--max-delay N]``."""
    args = _identify_parser().parse_args(argv)
    import sys

    from gcs.core.identify import identify
    from gcs.tune._logdata import flight_data_from_log
    from gcs.tune._report import identification_table

    data, warning = flight_data_from_log(args.log)
    if warning:
        print(f"gcs: warning: {warning}", file=sys.stderr)
    result = identify(data, max_delay=args.max_delay)
    if args.out:
        header = (
            f"Vehicle model identified by `gcs identify` from {Path(args.log).name}\n"
            f"({data.pose.shape[0]} ticks). Fly it: gcs sim SCENARIO --model FILE\n"
            f"R2: roll {result.roll.r2:.4f}, pitch {result.pitch.r2:.4f}, "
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


def tune_main(argv: Sequence[str]) -> int:
    """``gcs tune sweep|auto ...``."""
    if not argv or argv[0] not in ("sweep", "auto"):
        raise UsageError("gcs tune: choose sweep or auto (gcs tune sweep --help)")
    raise UsageError(f"gcs tune {argv[0]}: not available yet")

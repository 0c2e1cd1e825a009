"""``gcs secure init DIR``: set up a lab's roles on the bus (``docs/security.md``)."""

from __future__ import annotations

from collections.abc import Sequence

from gcs._cliutil import Parser, UsageError, whole

__all__ = ["main"]


def main(argv: Sequence[str]) -> int:
    """Entry point of ``gcs secure``."""
    p = Parser(
        prog="gcs secure",
        description="Credentials, certificates and one Zenoh config per role "
        "(controller, operator, observer, mocap), for --zenoh.",
    )
    sub = p.add_subparsers(dest="what", required=True)
    init = sub.add_parser("init", help="write a lab's files into DIR")
    init.add_argument("dir", metavar="DIR")
    init.add_argument(
        "--listen",
        default="tls/127.0.0.1:7447",
        metavar="tls/HOST:PORT",
        help="where the controller listens; every other role connects there "
        "(default tls/127.0.0.1:7447; a lab gives the controller machine's address)",
    )
    init.add_argument(
        "--vehicle",
        action="append",
        default=[],
        metavar="ID",
        help="the operator and mocap roles may command and feed only these vehicles "
        "(repeat; default every vehicle)",
    )
    init.add_argument("--days", type=whole(1, 3650), default=365, help="certificate validity")
    init.add_argument("--force", action="store_true", help="replace a lab already in DIR")
    args = p.parse_args(argv)
    from gcs.secure._lab import init_lab

    try:
        configs = init_lab(
            args.dir, listen=args.listen, vehicles=args.vehicle, days=args.days, force=args.force
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    print(f"gcs secure: a lab in {args.dir}, the controller listening on {args.listen}")
    for role, path in configs.items():
        print(f"  {role:<10} --zenoh {path}")
    print("  keys and passwords are mode 0600: copy each role's files only to its machines")
    return 0

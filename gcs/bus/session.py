"""Zenoh configuration and sessions.

The default keeps everything on this machine unless asked otherwise: peer mode,
multicast scouting **off** (nothing is announced on the LAN), and the session listens
only on the endpoints it is given (none by default) and connects only where told.
Gossip scouting stays on, so that peers that reach one another through a shared peer
or router find each other. The liveliness lease is 1 s (Zenoh's default is 10 s), so a
hung controller drops off ``gcs/*/alive`` within about a second.

For anything else (LAN peers, routers, TLS) pass a json5 file to :func:`load_config`;
``docs/protocol.md`` has examples.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import socket
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Final, Literal

import zenoh

__all__ = [
    "MODES",
    "BusError",
    "check_endpoint",
    "default_config",
    "free_tcp_port",
    "load_config",
    "open_session",
    "session_scope",
]

MODES: Final = ("peer", "client", "router")
"""Zenoh session modes."""

Mode = Literal["peer", "client", "router"]

_ENDPOINT = re.compile(
    r"(?P<proto>tcp|udp|tls|quic)/"
    r"(?P<host>\[[0-9A-Fa-f:.]+(?:%[A-Za-z0-9_.-]+)?\]|[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?)"
    r":(?P<port>\d{1,5})"
    r"(?P<tail>[?#].*)?"
)


class BusError(RuntimeError):
    """Zenoh could not open a session (e.g. a listen port is in use); one line."""


def check_endpoint(endpoint: str, *, role: str = "endpoint", allow_port_zero: bool = False) -> str:
    """Returns ``endpoint`` if it looks like ``tcp/HOST:PORT``, else raises ``ValueError``.

    ``udp/``, ``tls/`` and ``quic/`` are accepted too; HOST is a name, an IPv4 address or
    a bracketed IPv6 address (``tcp/[::1]:7447``); Zenoh's ``?metadata`` and ``#config``
    suffixes are kept.

    Args:
        endpoint: The endpoint text.
        role: How the message names it, e.g. ``"listen endpoint"``.
        allow_port_zero: Whether port 0 (any free port; only for listening) is allowed.
    """
    low = 0 if allow_port_zero else 1
    m = _ENDPOINT.fullmatch(endpoint) if isinstance(endpoint, str) else None
    if m is None or not low <= int(m.group("port")) <= 65535:
        raise ValueError(
            f"zenoh {role} must look like tcp/HOST:PORT (or udp/, tls/, quic/) with port "
            f"{low}-65535, got {endpoint!r}"
        )
    return endpoint


def default_config(
    *,
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    mode: Mode = "peer",
    lease_s: float = 1.0,
) -> zenoh.Config:
    """A Zenoh configuration that goes only where it is told.

    Args:
        listen: Endpoints to listen on, e.g. ``["tcp/127.0.0.1:7447"]``; none by default
            (``tcp/0.0.0.0:7447`` would open the port to the LAN). Not allowed in client
            mode.
        connect: Endpoints of peers or routers to connect to, e.g.
            ``["tcp/192.168.1.10:7447"]``.
        mode: ``"peer"`` (default), ``"client"`` (needs ``connect``) or ``"router"``
            (a hub other sessions connect to; Python can serve as one, no zenohd needed).
        lease_s: Liveliness lease, s, in [0.1, 60]: how soon a hung peer's tokens are
            dropped.

    Raises:
        ValueError: For an unknown mode, a malformed endpoint or a lease out of range.
    """
    if mode not in MODES:
        raise ValueError(f"zenoh mode must be one of {', '.join(MODES)}, got {mode!r}")
    if isinstance(listen, str) or isinstance(connect, str):
        raise ValueError("zenoh listen and connect must be lists of endpoints, not one string")
    listen_eps = [check_endpoint(e, role="listen endpoint", allow_port_zero=True) for e in listen]
    connect_eps = [check_endpoint(e, role="connect endpoint") for e in connect]
    if mode == "client" and listen_eps:
        raise ValueError("zenoh listen endpoints need mode peer or router, not client")
    if mode == "client" and not connect_eps:
        raise ValueError("zenoh mode client needs at least one connect endpoint")
    if (
        isinstance(lease_s, bool)
        or not isinstance(lease_s, int | float)
        or not (math.isfinite(lease_s) and 0.1 <= lease_s <= 60.0)
    ):
        raise ValueError(f"zenoh lease_s must be a number in [0.1, 60] s, got {lease_s!r}")
    lease = float(lease_s)
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", "true")
    cfg.insert_json5("listen/endpoints", json.dumps(listen_eps))
    cfg.insert_json5("connect/endpoints", json.dumps(connect_eps))
    cfg.insert_json5("transport/link/tx/lease", str(round(lease * 1000)))
    return cfg


def _clean(text: str) -> str:
    """One line out of a Zenoh error: no Rust source locations, no ASCII-art."""
    text = re.sub(r"\s+at\s+\S+\.rs:\d+\.?", "", text)
    m = re.search(r'msg: "(.*?)", location: Some\(Location \{ line: (\d+), column: (\d+)', text)
    if m is not None:
        return f"{m.group(1)} (line {m.group(2)} col {m.group(3)})"
    m = re.search(r"-->\s*(\d+):(\d+).*?=\s*(.+)", text, flags=re.S)
    if m is not None:
        return f"{m.group(3).strip()} (line {m.group(1)} col {m.group(2)})"
    return " ".join(text.split())


def load_config(path: str | os.PathLike[str]) -> zenoh.Config:
    """Reads a Zenoh json5 configuration file (the ``--zenoh`` option).

    The file is taken as written: none of :func:`default_config`'s choices are added.

    Raises:
        ValueError: One line, e.g. ``zenoh config 'lan.json5': no such file`` or
            ``zenoh config 'lan.json5': unknown variant `peerz` ... (line 1 col 8)``.
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"zenoh config {str(path)!r}: no such file")
    try:
        p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"zenoh config {str(path)!r}: cannot read it ({exc})") from None
    try:
        return zenoh.Config.from_file(str(p))
    except zenoh.ZError as exc:
        raise ValueError(f"zenoh config {str(path)!r}: {_clean(str(exc))}") from None


def open_session(config: zenoh.Config) -> zenoh.Session:
    """Opens a Zenoh session. Close it (or use :func:`session_scope`).

    Raises:
        BusError: One line, e.g. when a listen endpoint's port is in use.
    """
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        raise BusError(f"zenoh: cannot open a session: {_clean(str(exc))}") from None


@contextlib.contextmanager
def session_scope(config: zenoh.Config) -> Iterator[zenoh.Session]:
    """``with session_scope(cfg) as session:`` opens a session and always closes it.

    Closing matters: a process that still holds a Python-callback subscriber can hang at
    exit.

    Raises:
        BusError: If the session cannot be opened.
    """
    session = open_session(config)
    try:
        yield session
    finally:
        session.close()  # type: ignore[no-untyped-call]


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (for tests)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
    return port

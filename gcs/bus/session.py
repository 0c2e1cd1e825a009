"""Zenoh configuration and sessions.

The default keeps everything on this machine unless asked otherwise: peer mode,
multicast scouting **off** (nothing is announced on the LAN), and the session listens
only on the endpoints it is given (none by default) and connects only where told.
Gossip scouting stays on, so that peers that reach one another through a shared peer
or router find each other. The liveliness lease is 1 s (Zenoh's default is 10 s), so a
hung controller drops off ``gcs/*/alive`` within about a second.

For anything else (LAN peers, routers, TLS) pass a json5 file to :func:`load_config`;
``docs/protocol.md`` has examples, and ``gcs secure init`` writes one per role with
authentication and access control (``docs/security.md``). :func:`open_session` refuses a
configuration that reaches past loopback with no authentication unless told
``insecure=True`` (the ``--insecure`` flag), and warns whenever it listens on every
interface.
"""

from __future__ import annotations

import contextlib
import ipaddress
import json
import math
import os
import re
import socket
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, Final, Literal

import zenoh

__all__ = [
    "MODES",
    "BusError",
    "check_endpoint",
    "check_exposure",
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


def _get(config: zenoh.Config, key: str) -> Any:
    try:
        return json.loads(config.get_json(key))
    except (zenoh.ZError, ValueError):
        return None


def _endpoints(config: zenoh.Config, key: str, mode: str) -> list[str]:
    value = _get(config, key)
    if isinstance(value, dict):  # Zenoh's per-mode form: {router: [...], peer: [...]}
        value = value.get(mode, [])
    return [str(e) for e in value] if isinstance(value, list) else []


def _host(endpoint: str) -> str:
    body = endpoint.split("/", 1)[-1].split("#", 1)[0].split("?", 1)[0]
    host = body.rsplit(":", 1)[0] if ":" in body else body
    return host.strip("[]").split("%", 1)[0]


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a name: it may resolve to anything


def _is_wildcard(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_unspecified
    except ValueError:
        return False


def check_exposure(config: zenoh.Config, *, insecure: bool = False) -> list[str]:
    """Refuses a session that reaches past loopback with no authentication.

    Exposed: a listen or connect endpoint whose host is not a loopback address (a name
    counts as exposed), or multicast scouting on. Authenticated: Zenoh's user/password
    (``transport/auth/usrpwd``: ``user`` and ``password``, or a ``dictionary_file`` for the
    listening side), or TLS with a CA (``transport/link/tls/root_ca_certificate``) on every
    exposed endpoint, mutual (``enable_mtls``) where it listens.

    Args:
        config: The configuration about to be opened.
        insecure: Allow an exposed session without authentication (``--insecure``); it
            then comes back as a warning.

    Returns:
        Warnings to print at start, one line each: ``--insecure`` in use, or a listen
        endpoint on every interface (``tcp/0.0.0.0:...``, ``tcp/[::]:...``).

    Raises:
        ValueError: One line naming the endpoint and ``--insecure``.
    """
    mode = _get(config, "mode") or "peer"
    listen = _endpoints(config, "listen/endpoints", mode)
    connect = _endpoints(config, "connect/endpoints", mode)
    warnings = [
        f"warning: zenoh listens on every interface ({e}): anyone who can reach this machine "
        "can connect; give the address of one interface to narrow it"
        for e in listen
        if _is_wildcard(_host(e))
    ]
    usrpwd = _get(config, "transport/auth/usrpwd") or {}
    tls = _get(config, "transport/link/tls") or {}
    has_usrpwd = bool(usrpwd.get("user") and usrpwd.get("password"))
    has_dictionary = bool(usrpwd.get("dictionary_file"))
    has_ca = bool(tls.get("root_ca_certificate"))
    mtls = bool(tls.get("enable_mtls"))

    def secured(endpoint: str, listening: bool) -> bool:
        if has_dictionary if listening else has_usrpwd:
            return True
        return endpoint.split("/", 1)[0] in ("tls", "quic") and has_ca and (mtls or not listening)

    exposed = [
        (role, e)
        for role, eps, listening in (("listen", listen, True), ("connect", connect, False))
        for e in eps
        if not _is_loopback(_host(e)) and not secured(e, listening)
    ]
    multicast = _get(config, "scouting/multicast/enabled")
    if multicast is not False and not (has_dictionary or has_usrpwd):  # Zenoh's default: on
        exposed.append(("multicast scouting", "on"))
    if exposed:
        role, e = exposed[0]
        where = f"{role} endpoint {e}" if role != "multicast scouting" else "multicast scouting"
        if not insecure:
            raise ValueError(
                f"zenoh: {where} reaches past loopback and the bus has no authentication: "
                "set it up with `gcs secure init DIR` and --zenoh DIR/ROLE.json5, or pass "
                "--insecure to allow it anyway"
            )
        warnings.insert(
            0,
            f"warning: --insecure: {where} is open with no authentication; anyone who can "
            "reach it can arm, command and E-STOP the vehicles",
        )
    return warnings


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def open_session(
    config: zenoh.Config,
    *,
    insecure: bool = False,
    warn: Callable[[str], None] | None = None,
) -> zenoh.Session:
    """Opens a Zenoh session. Close it (or use :func:`session_scope`).

    The configuration passes :func:`check_exposure` first; its warnings go to ``warn``
    (standard error by default), on every start.

    Args:
        config: The configuration.
        insecure: Allow reaching past loopback with no authentication (``--insecure``).
        warn: Where warnings go, one line each.

    Raises:
        ValueError: A configuration that reaches past loopback with no authentication.
        BusError: One line, e.g. when a listen endpoint's port is in use.
    """
    for line in check_exposure(config, insecure=insecure):
        (warn or _stderr)(line)
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        raise BusError(f"zenoh: cannot open a session: {_clean(str(exc))}") from None


@contextlib.contextmanager
def session_scope(config: zenoh.Config, *, insecure: bool = False) -> Iterator[zenoh.Session]:
    """``with session_scope(cfg) as session:`` opens a session and always closes it.

    Closing matters: a process that still holds a Python-callback subscriber can hang at
    exit.

    Raises:
        ValueError: A configuration that reaches past loopback with no authentication.
        BusError: If the session cannot be opened.
    """
    session = open_session(config, insecure=insecure)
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

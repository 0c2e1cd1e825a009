"""``gcs secure init DIR``: credentials, certificates and one Zenoh config per role.

The trust boundary is Zenoh's own: every client authenticates twice to the controller's
listener, with a user name and password (``transport/auth/usrpwd``) and with a client
certificate signed by the lab's CA (mutual TLS), and the controller's ``access_control``
lets each role's user (and certificate common name) exchange only the messages of its role,
per key expression and message type (``docs/security.md``). Nothing here authenticates or
filters anything itself: it only writes the files Zenoh reads.
"""

from __future__ import annotations

import json
import os
import secrets
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

from gcs.bus import keys
from gcs.bus.session import check_endpoint
from gcs.secure._pki import Issued, issue, make_ca

__all__ = ["CLIENT_ROLES", "ROLES", "init_lab", "role_rules"]

ROLES: Final = ("controller", "operator", "observer", "mocap")
"""The roles, one Zenoh config file each."""

CLIENT_ROLES: Final = ("operator", "observer", "mocap")
"""The roles that connect to the controller (each a user of the controller's listener)."""

_READ: Final = (
    "declare_subscriber",
    "declare_liveliness_subscriber",
    "liveliness_query",
    "query",
)
_TO_CLIENT: Final = (
    "put",
    "delete",
    "reply",
    "liveliness_token",
    "declare_subscriber",
    "declare_queryable",
    "declare_liveliness_subscriber",
)


def _seen(vehicle: str) -> list[str]:
    # '@adv' chunks (the event cache of zenoh-ext) are matched only by name, never by '**'.
    return [
        f"gcs/{vehicle}/telemetry",
        f"gcs/{vehicle}/status",
        f"gcs/{vehicle}/events",
        f"gcs/{vehicle}/events/@adv/**",
        f"gcs/{vehicle}/config",
        f"gcs/{vehicle}/alive",
    ]


def role_rules(vehicles: Sequence[str] = ()) -> list[dict[str, Any]]:
    """The ``access_control`` rules of the controller's config (``"*"``: every vehicle).

    Args:
        vehicles: The vehicle ids an operator (and a mocap bridge) may command (feed);
            empty: all of them. Observers always see every vehicle.
    """
    commanded = list(vehicles) or ["*"]
    everything = ["gcs/**", "gcs/*/events/@adv/**"]
    return [
        {
            "id": "see",  # telemetry, status, events (and their cache), config, alive
            "messages": list(_READ),
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": _seen("*"),
        },
        {
            "id": "subscriber-token",  # zenoh-ext's advanced subscriber announces itself
            "messages": ["liveliness_token"],
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": ["gcs/*/events/@adv/**"],
        },
        {
            "id": "hear",  # what the controller sends to any authenticated role
            "messages": list(_TO_CLIENT),
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": everything,
        },
        {
            "id": "command",  # cmd/*, replay and the operator heartbeat
            "messages": ["query"],
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": [k for v in commanded for k in (f"gcs/{v}/cmd/*", f"gcs/{v}/replay")],
        },
        {
            "id": "heartbeat",
            "messages": ["put"],
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": [f"gcs/{v}/operator/heartbeat" for v in commanded],
        },
        {
            "id": "feed-mocap",
            "messages": ["put"],
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": [f"gcs/{v}/mocap" for v in commanded],
        },
        {
            "id": "mocap-subscriber",  # a bridge learns that the controller listens
            "messages": ["declare_subscriber"],
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": [f"gcs/{v}/mocap" for v in commanded],
        },
    ]


def _access_control(vehicles: Sequence[str]) -> dict[str, Any]:
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": role_rules(vehicles),
        # A subject is the user name AND the certificate's common name: both are needed.
        "subjects": [
            {"id": role, "usernames": [role], "cert_common_names": [role]} for role in CLIENT_ROLES
        ],
        "policies": [
            {
                "id": "observer",
                "subjects": ["observer"],
                "rules": ["see", "subscriber-token", "hear"],
            },
            {
                "id": "operator",
                "subjects": ["operator"],
                "rules": ["see", "subscriber-token", "hear", "command", "heartbeat"],
            },
            {"id": "mocap", "subjects": ["mocap"], "rules": ["feed-mocap", "mocap-subscriber"]},
        ],
    }


def _base(lease_ms: int = 1000) -> dict[str, Any]:
    # Gossip off: a peer that reached one of ours must not learn the controller's endpoint
    # from it (and stay connected to the controller after it left); every role connects
    # to the controller's endpoint by name, so gossip finds nothing that is needed.
    return {
        "mode": "peer",
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"link": {"tx": {"lease": lease_ms}}},
    }


def _host(endpoint: str) -> str:
    body = endpoint.split("/", 1)[1].split("#", 1)[0].split("?", 1)[0]
    return body.rsplit(":", 1)[0].strip("[]")


def _write(path: Path, data: bytes | str, *, private: bool = False) -> None:
    raw = data.encode() if isinstance(data, str) else data
    # Created with its final mode, so a key is never readable by others, even for a moment.
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600 if private else 0o644)
    with os.fdopen(fd, "wb") as f:
        f.write(raw)


def init_lab(
    directory: str | os.PathLike[str],
    *,
    listen: str = "tls/127.0.0.1:7447",
    vehicles: Sequence[str] = (),
    days: int = 365,
    force: bool = False,
) -> dict[str, Path]:
    """Writes a lab's credentials, certificates and Zenoh configs into ``directory``.

    Files: ``ca.pem`` (the lab's CA; its key ``ca.key`` stays here, for nothing else needs
    it), ``ROLE.pem`` / ``ROLE.key`` and ``ROLE.json5`` for each of :data:`ROLES`,
    ``passwords.txt`` (the controller's user/password dictionary). Keys and files holding a
    password are mode 0600.

    Args:
        directory: Where (created if missing).
        listen: The controller's endpoint, ``tls/HOST:PORT``; every client config connects
            there, and the controller's certificate is valid for HOST.
        vehicles: Vehicle ids the operator and mocap roles may command and feed (empty:
            every vehicle).
        days: Validity of the certificates, days, 1 to 3650.
        force: Overwrite an existing lab.

    Returns:
        The config file of each role.

    Raises:
        ValueError: One line, e.g. for an endpoint that is not TLS or a lab already there.
    """
    check_endpoint(listen, role="listen endpoint")
    if not listen.startswith("tls/"):
        raise ValueError(f"secure: --listen must be a tls/HOST:PORT endpoint, got {listen!r}")
    for v in vehicles:
        keys.check_vehicle_id(v)
    if isinstance(days, bool) or not isinstance(days, int) or not 1 <= days <= 3650:
        raise ValueError(f"secure: days must be an integer in [1, 3650], got {days!r}")
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    if (out / "controller.json5").exists() and not force:
        raise ValueError(f"secure: {str(out)!r} already holds a lab; pass --force to replace it")
    host = _host(listen)
    ca = make_ca(days=days)
    _write(out / "ca.pem", ca.cert_pem)
    _write(out / "ca.key", ca.key_pem, private=True)
    hosts = tuple(dict.fromkeys((host, "localhost", "127.0.0.1")))
    issued: dict[str, Issued] = {
        role: issue(ca, role, hosts=hosts if role == "controller" else (), days=days)
        for role in ROLES
    }
    for role, pair in issued.items():
        _write(out / f"{role}.pem", pair.cert_pem)
        _write(out / f"{role}.key", pair.key_pem, private=True)
    passwords = {role: secrets.token_urlsafe(24) for role in CLIENT_ROLES}
    _write(
        out / "passwords.txt",
        "".join(f"{role}:{pw}\n" for role, pw in passwords.items()),
        private=True,
    )
    root = out.resolve()
    configs: dict[str, Path] = {}
    controller = _base()
    controller["listen"] = {"endpoints": [listen]}
    controller["connect"] = {"endpoints": []}
    controller["transport"]["link"]["tls"] = {
        "root_ca_certificate": str(root / "ca.pem"),
        "listen_certificate": str(root / "controller.pem"),
        "listen_private_key": str(root / "controller.key"),
        "enable_mtls": True,
    }
    controller["transport"]["auth"] = {"usrpwd": {"dictionary_file": str(root / "passwords.txt")}}
    controller["access_control"] = _access_control(vehicles)
    configs["controller"] = out / "controller.json5"
    _write(configs["controller"], _json5("controller", controller), private=True)
    for role in CLIENT_ROLES:
        cfg = _base()
        cfg["listen"] = {"endpoints": []}  # a client of the controller listens nowhere
        cfg["connect"] = {
            "endpoints": [listen],
            # The controller may start later or restart: keep trying.
            "timeout_ms": -1,
            "exit_on_failure": False,
        }
        cfg["transport"]["link"]["tls"] = {
            "root_ca_certificate": str(root / "ca.pem"),
            "connect_certificate": str(root / f"{role}.pem"),
            "connect_private_key": str(root / f"{role}.key"),
            "enable_mtls": True,
            "verify_name_on_connect": True,
        }
        cfg["transport"]["auth"] = {"usrpwd": {"user": role, "password": passwords[role]}}
        configs[role] = out / f"{role}.json5"
        _write(configs[role], _json5(role, cfg), private=True)
    return configs


def _json5(role: str, body: dict[str, Any]) -> str:
    head = (
        f"// Zenoh config of the {role} role, written by `gcs secure init`.\n"
        f"// Use it with --zenoh; docs/security.md says what the role may do.\n"
    )
    return head + json.dumps(body, indent=2) + "\n"

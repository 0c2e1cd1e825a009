"""Zenoh key expressions: one tree per vehicle, ``gcs/<vehicle id>/...``.

Every key a controller, a UI or a user's script touches is built here, so that the
layout lives in one place (``docs/protocol.md`` describes it for users)::

    gcs/ID/alive               liveliness token of the controller
    gcs/ID/telemetry           every tick (120 Hz)
    gcs/ID/status              >= 2 Hz and immediately on change
    gcs/ID/events              state changes, command results, faults
    gcs/ID/cmd/NAME            queryable: one command per query, acked by a reply
    gcs/ID/config              queryable: the controller's configuration
    gcs/ID/operator/heartbeat  operators put a heartbeat here
    gcs/ID/mocap               external motion-capture pose of the vehicle
    gcs/ID/replay              queryable of ``gcs replay``: pause, resume, seek, speed
    gcs/mocap/BRIDGE/status    health of the mocap bridge BRIDGE (``gcs mocap``)

A vehicle id is 1 to 32 characters from ``A-Z a-z 0-9 _ -``: no ``/`` and none of
Zenoh's wildcard characters, so an id is always exactly one chunk of a key.
"""

from __future__ import annotations

import re
from typing import Final

__all__ = [
    "ALIVE_ANY",
    "COMMAND_NAMES",
    "EVENTS_ANY",
    "PREFIX",
    "STATUS_ANY",
    "TELEMETRY_ANY",
    "alive",
    "check_command",
    "check_vehicle_id",
    "cmd",
    "cmd_all",
    "command_of",
    "config",
    "events",
    "heartbeat",
    "mocap",
    "mocap_status",
    "replay",
    "status",
    "telemetry",
    "vehicle_of",
]

PREFIX: Final = "gcs"
"""First chunk of every key of this protocol."""

COMMAND_NAMES: Final[tuple[str, ...]] = (
    "gains",
    "trajectory",
    "arm",
    "disarm",
    "takeoff",
    "land",
    "hold",
    "start",
    "resume",
    "estop",
    "plant",
    "reset",
    "controller",
    "plant_options",
)
"""The commands a controller answers under ``gcs/ID/cmd/NAME``."""

ALIVE_ANY: Final = f"{PREFIX}/*/alive"
"""Liveliness tokens of all vehicles (subscribe with ``history=True`` to list them)."""

TELEMETRY_ANY: Final = f"{PREFIX}/*/telemetry"
"""Telemetry of all vehicles."""

STATUS_ANY: Final = f"{PREFIX}/*/status"
"""Status of all vehicles."""

EVENTS_ANY: Final = f"{PREFIX}/*/events"
"""Events of all vehicles."""

_ID = re.compile(r"[A-Za-z0-9_-]{1,32}")


def check_vehicle_id(vehicle: str) -> str:
    """Returns ``vehicle`` if it is a valid vehicle id, else raises ``ValueError``.

    Args:
        vehicle: 1 to 32 characters from ``A-Z a-z 0-9 _ -``.
    """
    if not isinstance(vehicle, str) or _ID.fullmatch(vehicle) is None:
        raise ValueError(
            f"vehicle id must be 1-32 characters from A-Z a-z 0-9 _ -, got {vehicle!r}"
        )
    return vehicle


def check_command(name: str) -> str:
    """Returns ``name`` if it is one of :data:`COMMAND_NAMES`, else raises ``ValueError``."""
    if name not in COMMAND_NAMES:
        raise ValueError(f"command must be one of {', '.join(COMMAND_NAMES)}, got {name!r}")
    return name


def _key(vehicle: str, *rest: str) -> str:
    return "/".join((PREFIX, check_vehicle_id(vehicle), *rest))


def alive(vehicle: str) -> str:
    """``gcs/ID/alive``: the controller's liveliness token."""
    return _key(vehicle, "alive")


def telemetry(vehicle: str) -> str:
    """``gcs/ID/telemetry``: one :class:`~gcs.bus.messages.Telemetry` per tick."""
    return _key(vehicle, "telemetry")


def status(vehicle: str) -> str:
    """``gcs/ID/status``: :class:`~gcs.bus.messages.Status`, >= 2 Hz and on change."""
    return _key(vehicle, "status")


def events(vehicle: str) -> str:
    """``gcs/ID/events``: :class:`~gcs.bus.messages.Event`, as they happen."""
    return _key(vehicle, "events")


def cmd(vehicle: str, name: str) -> str:
    """``gcs/ID/cmd/NAME``: the queryable that takes command ``name``.

    Raises:
        ValueError: If ``vehicle`` is not a valid id or ``name`` not in
            :data:`COMMAND_NAMES`.
    """
    return _key(vehicle, "cmd", check_command(name))


def cmd_all(vehicle: str) -> str:
    """``gcs/ID/cmd/*``: what a controller declares its one command queryable on."""
    return _key(vehicle, "cmd", "*")


def config(vehicle: str) -> str:
    """``gcs/ID/config``: queryable that replies with the controller's configuration."""
    return _key(vehicle, "config")


def heartbeat(vehicle: str) -> str:
    """``gcs/ID/operator/heartbeat``: operators put a :class:`~gcs.bus.messages.Heartbeat`."""
    return _key(vehicle, "operator", "heartbeat")


def mocap(vehicle: str) -> str:
    """``gcs/ID/mocap``: external motion-capture pose (:class:`~gcs.bus.messages.Pose`)."""
    return _key(vehicle, "mocap")


def mocap_status(bridge: str) -> str:
    """``gcs/mocap/BRIDGE/status``: the health of mocap bridge ``bridge`` (an id like a
    vehicle's; four chunks, so ``gcs/*/status`` never matches it)."""
    return "/".join((PREFIX, "mocap", check_vehicle_id(bridge), "status"))


def replay(vehicle: str) -> str:
    """``gcs/ID/replay``: queryable of a replayed vehicle (``gcs replay``) that takes a
    :class:`~gcs.bus.messages.ReplayRequest`: pause, resume, seek, speed."""
    return _key(vehicle, "replay")


def vehicle_of(key: object) -> str:
    """The vehicle id in a key of this protocol.

    Args:
        key: A ``str`` or a ``zenoh.KeyExpr`` such as ``gcs/qd1/telemetry``.

    Raises:
        ValueError: If ``key`` is not ``gcs/ID/...`` with a valid id.
    """
    text = str(key)
    parts = text.split("/")
    if len(parts) < 3 or parts[0] != PREFIX or _ID.fullmatch(parts[1]) is None:
        raise ValueError(f"key must look like {PREFIX}/ID/..., got {text!r}")
    return parts[1]


def command_of(key: object) -> str:
    """The command name in ``gcs/ID/cmd/NAME`` (not checked against :data:`COMMAND_NAMES`).

    Raises:
        ValueError: If ``key`` is not a command key.
    """
    text = str(key)
    parts = text.split("/")
    if len(parts) != 4 or parts[2] != "cmd" or not parts[3]:
        raise ValueError(f"key must look like {PREFIX}/ID/cmd/NAME, got {text!r}")
    vehicle_of(text)
    return parts[3]

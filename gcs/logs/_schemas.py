"""Channels of a flight log: topics, the messages that only logs carry, and JSON schemas.

Every channel is JSON (``message_encoding="json"``) with a JSON Schema (draft 2020-12,
``encoding="jsonschema"``), the combination Foxglove and the ``mcap`` tools read without
any plugin. The bus messages (telemetry, status, events) are stored exactly as the
controller publishes them; the schemas here are derived from the same ``msgspec`` structs,
so they cannot drift from the decoders.
"""

from __future__ import annotations

import json
from typing import Any, Final

import msgspec

from gcs.bus.messages import SCHEMA, Event, Status, Telemetry

__all__ = [
    "CHANNELS",
    "COMMANDS",
    "EVENTS",
    "LOG_FORMAT",
    "MOCAP",
    "STATUS",
    "TELEMETRY",
    "VEHICLE_PREFIX",
    "CommandRecord",
    "MocapRecord",
    "VehicleRecord",
    "json_schema",
    "schema_bytes",
]

LOG_FORMAT: Final = "1"
"""Version of the file layout (metadata ``gcs``, field ``format``)."""

TELEMETRY: Final = "/telemetry"
STATUS: Final = "/status"
EVENTS: Final = "/events"
COMMANDS: Final = "/commands"
MOCAP: Final = "/mocap"
VEHICLE_PREFIX: Final = "/vehicle/"
"""Topic prefix of the vehicle's own messages: ``/vehicle/ATTITUDE`` and so on."""


class CommandRecord(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """One command and its outcome, on ``/commands`` (a view of the command events).

    Attributes:
        schema: :data:`~gcs.bus.messages.SCHEMA`.
        vehicle: Vehicle id.
        stamp_ns: Wall clock of the controller when the command was decided, ns.
        t: Controller clock, s.
        command: The command's name, e.g. ``"gains"``.
        ok: Whether it was accepted.
        requester: Who asked (None when the request did not say, or did not decode).
        detail: ``"accepted"`` or why it was refused, one line.
        old: For ``gains``: the values before, by name (None for an unknown name).
        new: For ``gains``: the values asked for (accepted or not).
        data: What the command's reply held.
    """

    schema: int = SCHEMA
    vehicle: str
    stamp_ns: int
    t: float
    command: str
    ok: bool
    requester: str | None = None
    detail: str = ""
    old: dict[str, float | None] | None = None
    new: dict[str, float] | None = None
    data: dict[str, Any] = {}


class MocapRecord(msgspec.Struct, kw_only=True, frozen=True, gc=False, forbid_unknown_fields=True):
    """What the mocap source gave the controller at one tick, on ``/mocap``.

    Attributes:
        schema: :data:`~gcs.bus.messages.SCHEMA`.
        seq: The tick (same as the telemetry's ``seq``).
        t: Controller clock, s.
        stamp_ns: Wall clock of the tick, ns.
        pos: x, y, z, m (world, z up).
        rpy: Roll φ, pitch θ, yaw ψ, rad.
        valid: False for a dropout (the estimator coasted on this tick).
    """

    schema: int = SCHEMA
    seq: int
    t: float
    stamp_ns: int
    pos: tuple[float, float, float]
    rpy: tuple[float, float, float]
    valid: bool


class VehicleRecord(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """One message from the vehicle itself (MAVLink), on ``/vehicle/NAME``.

    Attributes:
        schema: :data:`~gcs.bus.messages.SCHEMA`.
        name: Message name, e.g. ``"ATTITUDE"``.
        stamp_ns: When it was received (wall clock), ns.
        fields: Its fields as the vehicle sent them (MAVLink's units and frame, NED).
    """

    schema: int = SCHEMA
    name: str
    stamp_ns: int
    fields: dict[str, Any]


def _inline(node: Any, defs: dict[str, Any]) -> Any:
    """Replaces every ``$ref`` into ``$defs`` by the definition (our types never recurse)."""
    if isinstance(node, dict):
        ref = node.get("$ref")
        if isinstance(ref, str) and ref.startswith("#/$defs/"):
            return _inline(defs[ref.removeprefix("#/$defs/")], defs)
        out = {k: _inline(v, defs) for k, v in node.items()}
        prefix = out.get("prefixItems")
        if isinstance(prefix, list) and prefix and all(p == prefix[0] for p in prefix):
            # A fixed-length array of one type (a Vec3): as plain "items", which every
            # JSON-schema reader (Foxglove's among them) knows; the same constraint.
            del out["prefixItems"]
            out["items"] = prefix[0]
        return out
    if isinstance(node, list):
        return [_inline(v, defs) for v in node]
    return node


def json_schema(cls: type[msgspec.Struct]) -> dict[str, Any]:
    """A self-contained JSON Schema (draft 2020-12) of one message struct."""
    raw = msgspec.json.schema(cls)
    body: dict[str, Any] = _inline(raw, raw.get("$defs", {}))
    body.pop("$defs", None)
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", **body}


def schema_bytes(cls: type[msgspec.Struct]) -> bytes:
    """:func:`json_schema` as the bytes of an MCAP schema record."""
    return json.dumps(json_schema(cls), separators=(",", ":")).encode()


CHANNELS: Final[dict[str, type[msgspec.Struct]]] = {
    TELEMETRY: Telemetry,
    STATUS: Status,
    EVENTS: Event,
    COMMANDS: CommandRecord,
    MOCAP: MocapRecord,
}
"""The fixed channels and their message types (``/vehicle/NAME`` channels come as needed,
all of type :class:`VehicleRecord`)."""

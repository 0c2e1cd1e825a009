"""JSON encoders and decoders of the bus messages, and the bounds on what they take.

Private module: ``gcs.bus.messages`` re-exports the public names. Every decoder checks the
payload's size before it parses a byte (:data:`MAX_REQUEST_BYTES`, :data:`MAX_PUBLISHED_BYTES`),
and a decoded request's strings and numbers are bounded too (:data:`MAX_STRING_CHARS`,
:data:`MAX_NAME_CHARS`): a hostile request costs the controller microseconds, and none of it
is echoed in full into a reply, an event or the flight log.
"""

from __future__ import annotations

import json
import math
import time
import types
from collections.abc import Mapping, Sequence
from typing import Any, Final, Protocol, TypeVar

import msgspec
import numpy as np
import numpy.typing as npt

from gcs.bus._explain import clip, explain_json, explain_validation, show
from gcs.bus._schemas import (
    MAX_PLANT_OPTIONS,
    REQUEST_TYPES,
    SCHEMA,
    BadMessage,
    BadRequest,
    CmdMsg,
    CommandRequest,
    Config,
    ControllerRequest,
    Event,
    GainsRequest,
    Heartbeat,
    PlantOptionsRequest,
    PlantRequest,
    Pose,
    RefMsg,
    ReplayRequest,
    Reply,
    StateMsg,
    Status,
    Telemetry,
    TrajectoryRequest,
)

__all__ = [
    "MAX_NAME_CHARS",
    "MAX_PUBLISHED_BYTES",
    "MAX_REQUEST_BYTES",
    "MAX_STRING_CHARS",
    "Payload",
    "decode_config",
    "decode_event",
    "decode_heartbeat",
    "decode_pose",
    "decode_replay_request",
    "decode_reply",
    "decode_request",
    "decode_status",
    "decode_telemetry",
    "encode",
    "encode_reply",
    "encode_request",
    "encode_telemetry",
]

MAX_REQUEST_BYTES: Final[Mapping[str, int]] = types.MappingProxyType(
    {
        # 500 waypoints (the controller's cap) pretty-printed take about 100 kB; a
        # 10^6-point trajectory (32 MB) is refused by its length alone, in microseconds.
        "trajectory": 256 * 1024,
        "controller": 64 * 1024,
        "plant_options": 64 * 1024,
        "replay": 4 * 1024,
        **{
            name: 16 * 1024
            for name in REQUEST_TYPES
            if name not in ("trajectory", "controller", "plant_options")
        },
    }
)
"""Largest payload of each request, bytes, checked before decoding (``replay`` included)."""

MAX_PUBLISHED_BYTES: Final[Mapping[str, int]] = types.MappingProxyType(
    {
        "telemetry": 16 * 1024,  # one sample is about 800 bytes
        "status": 256 * 1024,
        "event": 256 * 1024,
        "heartbeat": 4 * 1024,
        "pose": 4 * 1024,
        "config": 1024 * 1024,
        "reply": 1024 * 1024,
    }
)
"""Largest payload of each published message (and of a reply or the config), bytes."""

MAX_NAME_CHARS: Final = 128
"""Longest ``requester`` (or heartbeat ``operator``), characters."""

MAX_STRING_CHARS: Final = 256
"""Longest string anywhere else in a request (names, plugin parameters, dict keys)."""

_NAME_FIELDS: Final = frozenset({"requester", "operator"})


def _enc_hook(obj: Any) -> Any:
    """Lets numpy scalars and arrays through (``np.float64(1.0)`` → ``1.0``)."""
    if isinstance(obj, np.ndarray | np.generic):
        return obj.tolist()
    raise TypeError(f"cannot encode objects of type {type(obj).__name__}")


_ENCODER = msgspec.json.Encoder(enc_hook=_enc_hook)
_M = TypeVar("_M", bound=msgspec.Struct)

_WHAT: Final[dict[type, str]] = {
    Telemetry: "telemetry",
    Status: "status",
    Event: "event",
    Heartbeat: "heartbeat",
    Pose: "pose",
}


def _nonfinite_path(value: Any, path: str) -> str | None:
    """Path of the first non-finite float inside ``value``, or None."""
    if isinstance(value, float | np.floating):
        return None if math.isfinite(value) else path
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, msgspec.Struct):
        for name in value.__struct_fields__:
            found = _nonfinite_path(getattr(value, name), f"{path}.{name}" if path else name)
            if found is not None:
                return found
    elif isinstance(value, Mapping):
        for key, item in value.items():
            found = _nonfinite_path(item, f"{path}.{key}" if path else str(key))
            if found is not None:
                return found
    elif isinstance(value, list | tuple):
        for i, item in enumerate(value):
            found = _nonfinite_path(item, f"{path}[{i}]")
            if found is not None:
                return found
    return None


def encode(msg: msgspec.Struct) -> bytes:
    """JSON bytes of any message of this module (status, event, heartbeat, requests …).

    Raises:
        ValueError: If a number is NaN or infinite (``status: rmse_mm.x must be finite``).
    """
    bad = _nonfinite_path(msg, "")
    if bad is not None:
        what = _WHAT.get(type(msg), type(msg).__name__)
        raise ValueError(f"{what}: {bad} must be finite")
    return _ENCODER.encode(msg)


class _HasToBytes(Protocol):
    def to_bytes(self) -> bytes: ...


Payload = bytes | bytearray | memoryview | _HasToBytes | None
"""What a decoder takes: bytes, or a ``zenoh.ZBytes``, or None (an empty query)."""


def _as_bytes(payload: Payload) -> bytes:
    if payload is None:
        return b""
    if isinstance(payload, bytes):
        return payload
    if isinstance(payload, bytearray | memoryview):
        return bytes(payload)
    return payload.to_bytes()


_Floats = npt.NDArray[np.float64] | Sequence[float]


def _floats(values: _Floats) -> list[float]:
    if isinstance(values, np.ndarray):
        out: list[float] = values.tolist()
        return out
    return [float(v) for v in values]


def encode_telemetry(
    *,
    vehicle: str,
    seq: int,
    t: float,
    state: _Floats,
    ref: _Floats,
    s: _Floats,
    cmd: _Floats,
    flight_state: str,
    gains_rev: int,
    stamp_ns: int | None = None,
) -> bytes:
    """JSON bytes of one :class:`Telemetry` sample, fast enough for every tick (~5 µs).

    The arrays use the layouts of ``gcs.core.layout``, so the loop can pass its own
    buffers; numpy arrays or sequences of floats are accepted.

    Args:
        vehicle: Vehicle id (not re-checked here).
        seq: Tick counter.
        t: Controller clock, s.
        state: Estimated state, 12 values (at least x … psi, the first 9).
        ref: Reference, 12 values (at least x_d … psi_d, the first 10).
        s: Sliding variables s_x, s_y, s_z, s_ψ.
        cmd: Command, 5 values (at least phi_d, theta_d, yaw_rate_d, thrust).
        flight_state: Flight state name.
        gains_rev: Revision of the gains in use.
        stamp_ns: Wall clock, ns; None takes ``time.time_ns()`` now.

    Raises:
        ValueError: If an array is too short or holds NaN or infinity.
    """
    st = _floats(state)
    rf = _floats(ref)
    ss = _floats(s)
    c = _floats(cmd)
    t = float(t)
    if not math.isfinite(t + sum(st) + sum(rf) + sum(ss) + sum(c)):
        _check_finite(t, st, rf, ss, c)
    try:
        msg = Telemetry(
            vehicle=vehicle,
            seq=int(seq),
            t=t,
            stamp_ns=time.time_ns() if stamp_ns is None else stamp_ns,
            state=StateMsg(
                pos=(st[0], st[1], st[2]), vel=(st[3], st[4], st[5]), rpy=(st[6], st[7], st[8])
            ),
            ref=RefMsg(
                pos=(rf[0], rf[1], rf[2]),
                vel=(rf[3], rf[4], rf[5]),
                acc=(rf[6], rf[7], rf[8]),
                yaw=rf[9],
            ),
            s=(ss[0], ss[1], ss[2], ss[3]),
            cmd=CmdMsg(roll=c[0], pitch=c[1], yaw_rate=c[2], thrust_n=c[3]),
            flight_state=flight_state,
            gains_rev=int(gains_rev),
        )
    except IndexError:
        raise ValueError(
            "telemetry: state needs 9 values, ref 10, s 4, cmd 4, got "
            f"{len(st)}, {len(rf)}, {len(ss)} and {len(c)}"
        ) from None
    return _ENCODER.encode(msg)


def _check_finite(
    t: float, st: list[float], rf: list[float], ss: list[float], c: list[float]
) -> None:
    """Raises the ValueError that names the first non-finite telemetry value, if any.

    Called only when the quick test (a sum) fails, which huge finite values can also do.
    """
    named = {"t": [t], "state": st, "ref": rf, "s": ss, "cmd": c}
    for name, values in named.items():
        for i, v in enumerate(values):
            if not math.isfinite(v):
                where = name if name == "t" else f"{name}[{i}]"
                raise ValueError(f"telemetry: {where} must be finite, got {v}")


def encode_reply(*, ok: bool, error: str | None = None, **data: Any) -> bytes:
    """JSON bytes of a command's reply: ``{"ok": true, ...}`` or ``{"ok": false, "error": ...}``.

    Args:
        ok: Whether the command was accepted.
        error: Why not, one line; required when ``ok`` is false, refused when it is true.
        **data: Other fields to send, e.g. ``gains_rev=4``.
    """
    if ok and error is not None:
        raise ValueError("reply: error must be None when ok is true")
    if not ok and not error:
        raise ValueError("reply: error must be a non-empty string when ok is false")
    body: dict[str, Any] = {"ok": ok}
    if not ok:
        body["error"] = error
    body.update(data)
    bad = _nonfinite_path(body, "")
    if bad is not None:
        raise ValueError(f"reply: {bad} must be finite")
    return _ENCODER.encode(body)


# --------------------------------------------------------------------------- decoding

_DECODERS: dict[type, msgspec.json.Decoder[Any]] = {}


def _decoder(cls: type[_M]) -> msgspec.json.Decoder[_M]:
    dec = _DECODERS.get(cls)
    if dec is None:
        dec = _DECODERS[cls] = msgspec.json.Decoder(cls)
    return dec


def _decode(cls: type[_M], data: bytes, what: str, error: type[BadMessage]) -> _M:
    try:
        msg = _decoder(cls).decode(data)
    except RecursionError:
        raise error(f"{what}: payload nests too deep") from None
    except msgspec.ValidationError as exc:
        try:
            explained = explain_validation(str(exc), data)
        except RecursionError:
            explained = "payload nests too deep"
        raise error(f"{what}: {explained}") from None
    except msgspec.DecodeError as exc:
        raise error(f"{what}: {explain_json(str(exc), data)}") from None
    schema = getattr(msg, "schema", SCHEMA)
    if schema != SCHEMA:
        raise error(f"{what}: schema {show(schema)} is not supported (this side speaks {SCHEMA})")
    return msg


def _within(payload: Payload, what: str, limit: int, error: type[BadMessage]) -> bytes:
    """The payload's bytes, once its size is known to be at most ``limit``.

    A ``zenoh.ZBytes`` is measured before it is copied out, so a 32 MB payload costs
    neither the copy nor the parse.
    """
    size = getattr(payload, "__len__", None)
    if size is not None and not isinstance(payload, bytes | bytearray | memoryview):
        n = size()
        if n > limit:
            raise error(f"{what}: payload is {n} bytes, at most {limit}")
    data = _as_bytes(payload)
    if len(data) > limit:
        raise error(f"{what}: payload is {len(data)} bytes, at most {limit}")
    return data


_INT_LIMIT: Final = 2**63  # what msgspec itself allows in an integer field


def _unbounded(value: Any, path: str, limit: int) -> str | None:
    """Why ``value`` (at ``path``) is out of bounds, one line, or None.

    Strings (dict keys too) at most ``limit`` characters (:data:`MAX_NAME_CHARS` for
    ``requester``); numbers finite, integers within ±2^63 (a 400-digit integer in a plugin's
    parameters would become an OverflowError wherever it meets a float).
    """
    if isinstance(value, str):
        if len(value) > limit:
            return f"{path or 'value'} must be at most {limit} characters, got {len(value)}"
        return None
    if isinstance(value, bool) or value is None:
        return None
    if isinstance(value, int):
        if abs(value) >= _INT_LIMIT:
            return f"{path or 'value'} must be a finite number, got {show(value)}"
        return None
    if isinstance(value, float):
        return None if math.isfinite(value) else f"{path or 'value'} must be finite"
    if isinstance(value, msgspec.Struct):
        for name in value.__struct_fields__:
            sub = f"{path}.{name}" if path else name
            lim = MAX_NAME_CHARS if name in _NAME_FIELDS else MAX_STRING_CHARS
            found = _unbounded(getattr(value, name), sub, lim)
            if found is not None:
                return found
    elif isinstance(value, Mapping):
        for key, item in value.items():
            if isinstance(key, str) and len(key) > MAX_STRING_CHARS:
                return (
                    f"{path or 'value'} has a key of {len(key)} characters, "
                    f"at most {MAX_STRING_CHARS}"
                )
            found = _unbounded(item, f"{path}.{clip(str(key))}" if path else clip(str(key)), limit)
            if found is not None:
                return found
    elif isinstance(value, list | tuple):
        for i, item in enumerate(value):
            found = _unbounded(item, f"{path}[{i}]", limit)
            if found is not None:
                return found
    return None


def _check_bounded(msg: msgspec.Struct, what: str, error: type[BadMessage]) -> None:
    try:
        problem = _unbounded(msg, "", MAX_STRING_CHARS)
    except RecursionError:
        problem = "payload nests too deep"
    if problem is not None:
        raise error(f"{what}: {problem}")


def _decode_published(cls: type[_M], payload: Payload, what: str) -> _M:
    data = _within(payload, what, MAX_PUBLISHED_BYTES[what], BadMessage)
    if not data.strip():
        raise BadMessage(f"{what}: payload is empty")
    return _decode(cls, data, what, BadMessage)


def decode_telemetry(payload: Payload) -> Telemetry:
    """Decodes a :class:`Telemetry` payload (bytes or ``zenoh.ZBytes``).

    Raises:
        BadMessage: One line naming the field, e.g. ``telemetry: seq must be an integer``.
    """
    return _decode_published(Telemetry, payload, "telemetry")


def decode_status(payload: Payload) -> Status:
    """Decodes a :class:`Status` payload.

    Raises:
        BadMessage: One line naming the field.
    """
    return _decode_published(Status, payload, "status")


def decode_event(payload: Payload) -> Event:
    """Decodes an :class:`Event` payload.

    Raises:
        BadMessage: One line naming the field.
    """
    return _decode_published(Event, payload, "event")


def decode_heartbeat(payload: Payload) -> Heartbeat:
    """Decodes a :class:`Heartbeat` payload (``operator`` at most :data:`MAX_NAME_CHARS`).

    Raises:
        BadMessage: One line naming the field.
    """
    beat = _decode_published(Heartbeat, payload, "heartbeat")
    _check_bounded(beat, "heartbeat", BadMessage)
    return beat


def decode_pose(payload: Payload) -> Pose:
    """Decodes a mocap :class:`Pose` payload.

    Raises:
        BadMessage: One line naming the field.
    """
    pose = _decode_published(Pose, payload, "pose")
    _check_bounded(pose, "pose", BadMessage)
    return pose


def decode_config(payload: Payload) -> Config:
    """Decodes the reply of a ``gcs/ID/config`` query (unknown fields are kept out, allowed).

    Raises:
        BadMessage: One line naming the field.
    """
    return _decode_published(Config, payload, "config")


def decode_request(name: str, payload: Payload) -> CommandRequest:
    """Decodes the payload of a query on ``gcs/ID/cmd/NAME`` into its request struct.

    An empty payload (or none) stands for ``{}``: fine for the commands whose fields all
    have defaults. The bus checks shape, types and bounds only (size before parsing, then
    string lengths and numbers); the controller checks ranges and states, and refuses in
    its reply.

    Args:
        name: The command name, a key of :data:`REQUEST_TYPES`.
        payload: JSON bytes, a ``zenoh.ZBytes`` or None.

    Raises:
        BadRequest: One line naming the command and the field, e.g.
            ``takeoff: height must be a number, got 'high'``.
    """
    cls = REQUEST_TYPES.get(name)
    if cls is None:
        raise BadRequest(
            f"unknown command {clip(str(name))!r}; choose from {', '.join(REQUEST_TYPES)}"
        )
    data = _within(payload, name, MAX_REQUEST_BYTES[name], BadRequest)
    if not data.strip():
        data = b"{}"
    req = _decode(cls, data, name, BadRequest)
    _check_bounded(req, name, BadRequest)
    if isinstance(req, GainsRequest) and not req.gains:
        raise BadRequest("gains: gains must name at least one gain")
    if isinstance(req, TrajectoryRequest):
        if (req.name is None) == (req.waypoints is None):
            raise BadRequest("trajectory: give exactly one of name or waypoints")
        if req.name is not None and not req.name:
            raise BadRequest("trajectory: name must not be empty")
        if req.waypoints is not None and not req.waypoints:
            raise BadRequest("trajectory: waypoints must not be empty")
    if isinstance(req, PlantRequest) and not req.plant:
        raise BadRequest("plant: plant must not be empty")
    if isinstance(req, ControllerRequest) and not req.name:
        raise BadRequest("controller: name must not be empty")
    if isinstance(req, PlantOptionsRequest) and len(req.options) > MAX_PLANT_OPTIONS:
        raise BadRequest(
            f"plant_options: options must number at most {MAX_PLANT_OPTIONS}, "
            f"got {len(req.options)}"
        )
    return req


def decode_replay_request(payload: Payload) -> ReplayRequest:
    """Decodes the payload of a query on ``gcs/ID/replay`` (empty stands for ``info``).

    Raises:
        BadRequest: One line naming the field, e.g. ``replay: seek needs t``.
    """
    data = _within(payload, "replay", MAX_REQUEST_BYTES["replay"], BadRequest)
    if not data.strip():
        data = b"{}"
    req = _decode(ReplayRequest, data, "replay", BadRequest)
    _check_bounded(req, "replay", BadRequest)
    if req.action == "seek" and req.t is None:
        raise BadRequest("replay: seek needs t (the recorded controller clock, s)")
    if req.action == "speed":
        if req.speed is None:
            raise BadRequest("replay: speed needs speed (0.05 to 50)")
        if not 0.05 <= req.speed <= 50.0:
            raise BadRequest(f"replay: speed must be in [0.05, 50], got {req.speed:g}")
    return req


def encode_request(name: str, body: Mapping[str, Any] | None = None, *, requester: str) -> bytes:
    """JSON bytes of a request, checked here exactly as the controller will check it.

    What the UI (or a script) sends: ``body`` goes through :func:`decode_request` (or
    :func:`decode_replay_request` for ``name="replay"``), so a request that would be refused
    for its shape is refused on this side with the same line, and what goes on the wire is
    the request struct.

    Args:
        name: A command name (a key of :data:`REQUEST_TYPES`) or ``"replay"``.
        body: The request's fields without ``requester``, e.g. ``{"height": 1.0}``.
        requester: Who asks, e.g. ``"ui@laptop"``.

    Raises:
        BadRequest: One line naming the field.
    """
    payload = {**(body or {}), "requester": requester}
    try:
        data = json.dumps(payload, allow_nan=False).encode()
    except ValueError:
        raise BadRequest(f"{name}: values must be finite numbers") from None
    except TypeError as exc:
        raise BadRequest(f"{name}: {exc}") from None
    req = decode_replay_request(data) if name == "replay" else decode_request(name, data)
    return _ENCODER.encode(req)


def decode_reply(payload: Payload) -> Reply:
    """Decodes a command's reply.

    Raises:
        BadMessage: If it is not ``{"ok": bool, ...}`` with a string ``error`` when not ok.
    """
    data = _within(payload, "reply", MAX_PUBLISHED_BYTES["reply"], BadMessage)
    try:
        body = msgspec.json.decode(data)
    except msgspec.DecodeError as exc:
        raise BadMessage(f"reply: {explain_json(str(exc), data)}") from None
    except msgspec.ValidationError as exc:
        raise BadMessage(f"reply: {explain_validation(str(exc), data)}") from None
    if not isinstance(body, dict):
        raise BadMessage("reply: payload must be a JSON object")
    ok = body.pop("ok", None)
    if not isinstance(ok, bool):
        raise BadMessage(f"reply: ok must be true or false, got {show(ok)}")
    error = body.pop("error", None)
    if not ok and not isinstance(error, str):
        raise BadMessage(f"reply: error must be a string when ok is false, got {show(error)}")
    if ok and error is not None:
        raise BadMessage("reply: error must be absent when ok is true")
    return Reply(ok=ok, error=error, data=body)

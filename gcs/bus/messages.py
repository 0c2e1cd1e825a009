"""Message schemas of the bus, and their JSON encoders and decoders.

Every payload is a UTF-8 JSON object, so that any language (or ``zenoh`` and ``json`` in a
few lines of Python) can read and write it; ``docs/protocol.md`` shows each one. The
schemas are ``msgspec`` structs: decoding checks every field's type and refuses unknown
fields, and every error is one line that names the field.

Conventions: SI units, radians, world frame z up (see ``gcs.core.layout``). Each message
carries its source's timestamps: ``stamp_ns`` is the wall clock of the sender
(``time.time_ns()``), ``t`` the controller's own clock, s since it started. Every message
published by a controller has ``schema`` (:data:`SCHEMA`); requests may leave it out.
Non-finite numbers are refused both ways (JSON has no NaN or infinity).
"""

from __future__ import annotations

import json
import math
import re
import statistics
import time
import types
from collections.abc import Mapping, Sequence
from typing import Any, Final, Literal, Protocol, TypeVar

import msgspec
import numpy as np
import numpy.typing as npt

__all__ = [
    "REQUEST_TYPES",
    "SCHEMA",
    "BadMessage",
    "BadRequest",
    "CmdMsg",
    "CommandRequest",
    "ControllerRequest",
    "Event",
    "EventKind",
    "GainsRequest",
    "Heartbeat",
    "LoopMsg",
    "PlantOptionMsg",
    "PlantOptionsRequest",
    "PlantRequest",
    "Pose",
    "RefMsg",
    "ReplayRequest",
    "Reply",
    "RmseMsg",
    "SimpleRequest",
    "StateMsg",
    "Status",
    "TakeoffRequest",
    "Telemetry",
    "TrajectoryInfo",
    "TrajectoryRequest",
    "WaypointMsg",
    "bench_encode",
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
    "encode_telemetry",
]

SCHEMA: Final = 1
MAX_PLANT_OPTIONS: Final = 8
"""Version of these schemas; a decoder refuses any other."""

Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]
EventKind = Literal["state", "command", "fault", "info"]


class BadMessage(ValueError):
    """A payload that does not match its schema; the message is one line naming the field."""


class BadRequest(BadMessage):
    """A command request that cannot be decoded, e.g. ``takeoff: height must be finite``."""


# --------------------------------------------------------------------------- telemetry


class StateMsg(msgspec.Struct, kw_only=True, frozen=True, gc=False, forbid_unknown_fields=True):
    """Estimated state of the vehicle.

    Attributes:
        pos: x, y, z, m (world, z up).
        vel: vx, vy, vz, m/s.
        rpy: Roll φ, pitch θ, yaw ψ, rad (ZYX Euler angles).
    """

    pos: Vec3
    vel: Vec3
    rpy: Vec3


class RefMsg(msgspec.Struct, kw_only=True, frozen=True, gc=False, forbid_unknown_fields=True):
    """Reference (trajectory sample) the controller tracks at this tick.

    Attributes:
        pos: x_d, y_d, z_d, m.
        vel: Desired velocity, m/s.
        acc: Desired acceleration, m/s^2.
        yaw: ψ_d, rad.
    """

    pos: Vec3
    vel: Vec3
    acc: Vec3
    yaw: float


class CmdMsg(msgspec.Struct, kw_only=True, frozen=True, gc=False, forbid_unknown_fields=True):
    """Command sent to the attitude autopilot at this tick.

    Attributes:
        roll: φ_d, rad.
        pitch: θ_d, rad.
        yaw_rate: ψ̇_d, rad/s.
        thrust_n: Collective thrust u1, N.
    """

    roll: float
    pitch: float
    yaw_rate: float
    thrust_n: float


class Telemetry(msgspec.Struct, kw_only=True, frozen=True, gc=False, forbid_unknown_fields=True):
    """One control tick, published on ``gcs/ID/telemetry`` every tick (120 Hz).

    Attributes:
        schema: :data:`SCHEMA`.
        vehicle: Vehicle id.
        seq: Tick counter, +1 per tick (a gap means lost samples).
        t: Controller clock, s.
        stamp_ns: Wall clock of the controller at this tick, ns since the Unix epoch.
        state: Estimated state.
        ref: Reference.
        s: Sliding variables s_x, s_y, s_z, s_ψ (paper eq 14), in m/s (rad/s for ψ).
        cmd: Command to the autopilot.
        flight_state: The flight state machine's state, e.g. ``"tracking"``.
        gains_rev: Revision of the gains in use (+1 on each accepted change).
    """

    schema: int = SCHEMA
    vehicle: str
    seq: int
    t: float
    stamp_ns: int
    state: StateMsg
    ref: RefMsg
    s: Vec4
    cmd: CmdMsg
    flight_state: str
    gains_rev: int


# --------------------------------------------------------------------------- status


class TrajectoryInfo(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """The trajectory loaded in the controller.

    Attributes:
        name: Generator name (``"circle"`` …) or ``"waypoints"``.
        params: The generator's parameters as given (SI units).
        duration: Length of the trajectory, s.
        progress: Fraction flown, 0 to 1 (0 until ``start``).
    """

    name: str
    params: dict[str, Any] = {}
    duration: float
    progress: float = 0.0


class LoopMsg(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Health of the fixed-rate loop.

    Attributes:
        rate_hz: Measured tick rate, Hz.
        jitter_p99_ms: 99th percentile of |tick start − schedule|, ms.
        overruns: Ticks that ran past their deadline since start.
    """

    rate_hz: float
    jitter_p99_ms: float
    overruns: int


class RmseMsg(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Tracking RMSE of position against the reference, per axis, mm."""

    x: float
    y: float
    z: float


class Status(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Slow-changing state, on ``gcs/ID/status`` at >= 2 Hz and immediately on change.

    Attributes:
        schema: :data:`SCHEMA`.
        vehicle: Vehicle id.
        stamp_ns: Wall clock of the controller, ns since the Unix epoch.
        t: Controller clock, s.
        armed: Whether the vehicle is armed.
        flight_state: The flight state machine's state.
        plant: ``"sim"`` or ``"mavlink"`` (or a plugin's plant); ``"replay"`` when
            ``gcs replay`` plays back a recorded flight.
        controller: ``"smc"``, ``"smc-pid"``, ``"pid"`` …
        gains: Gains in use by name (the paper's names, e.g. ``lambda_x``).
        gains_rev: Revision of ``gains``.
        trajectory: The loaded trajectory, or None.
        loop: Loop health.
        link_age_s: Age of the last message from the vehicle, s (None: no link yet).
        mocap_age_s: Age of the last mocap pose, s (None: none yet).
        operator_age_s: Age of the last operator heartbeat, s (None: none yet).
        faults: Active faults, e.g. ``["mocap_timeout"]``.
        rmse_mm: Tracking RMSE per axis, mm.
        plant_options: The plant plugins pushing the sim vehicle, by name.
    """

    schema: int = SCHEMA
    vehicle: str
    stamp_ns: int
    t: float
    armed: bool
    flight_state: str
    plant: str
    controller: str
    gains: dict[str, float]
    gains_rev: int
    trajectory: TrajectoryInfo | None = None
    loop: LoopMsg
    link_age_s: float | None = None
    mocap_age_s: float | None = None
    operator_age_s: float | None = None
    faults: list[str] = []
    rmse_mm: RmseMsg
    plant_options: list[str] = []


class Event(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Something that happened, on ``gcs/ID/events``.

    Attributes:
        schema: :data:`SCHEMA`.
        vehicle: Vehicle id.
        stamp_ns: Wall clock of the controller, ns since the Unix epoch.
        t: Controller clock, s.
        kind: ``"state"`` (flight state change), ``"command"`` (a command's outcome),
            ``"fault"`` or ``"info"``.
        name: What, e.g. the new state, the command's name or the fault's name.
        ok: False for a refused command or a raised fault.
        detail: One line for a person.
        requester: Who asked, for command events.
        data: Machine-readable details.
    """

    schema: int = SCHEMA
    vehicle: str
    stamp_ns: int
    t: float
    kind: EventKind
    name: str
    ok: bool = True
    detail: str = ""
    requester: str | None = None
    data: dict[str, Any] = {}


class Heartbeat(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """An operator's heartbeat, put on ``gcs/ID/operator/heartbeat`` (e.g. at 5 Hz).

    Attributes:
        schema: :data:`SCHEMA`.
        operator: Who is watching, e.g. ``"ui@laptop"``.
        stamp_ns: Wall clock of the operator, ns since the Unix epoch.
    """

    schema: int = SCHEMA
    operator: str
    stamp_ns: int


class Pose(msgspec.Struct, kw_only=True, frozen=True, gc=False, forbid_unknown_fields=True):
    """A motion-capture pose, put on ``gcs/ID/mocap`` by an external mocap bridge.

    Attributes:
        schema: :data:`SCHEMA`.
        stamp_ns: Time of the measurement (wall clock), ns since the Unix epoch.
        pos: x, y, z, m (world, z up).
        quat: Attitude quaternion w, x, y, z (body to world).
    """

    schema: int = SCHEMA
    stamp_ns: int
    pos: Vec3
    quat: Vec4


# --------------------------------------------------------------------------- requests


class CommandRequest(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Base of the command requests (the payload of a query on ``gcs/ID/cmd/NAME``).

    Attributes:
        schema: :data:`SCHEMA`; may be left out.
        requester: Who asks, echoed in the command's event (e.g. ``"script@lab-pc"``).
    """

    schema: int = SCHEMA
    requester: str | None = None


class SimpleRequest(CommandRequest, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Request of the commands without arguments: arm, disarm, land, hold, start, estop, reset."""


class GainsRequest(CommandRequest, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Change some gains; the rest keep their values. The change ramps in (see protocol).

    Attributes:
        gains: New values by name, e.g. ``{"lambda_x": 3.0}``.
    """

    gains: dict[str, float]


class WaypointMsg(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """A waypoint of a custom trajectory.

    Attributes:
        t: Time from the trajectory's start, s.
        x: m.
        y: m.
        z: m.
        yaw: ψ, rad; None keeps the yaw of the previous waypoint.
    """

    t: float
    x: float
    y: float
    z: float
    yaw: float | None = None


class TrajectoryRequest(CommandRequest, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Load a trajectory: a generator by name, or waypoints (exactly one of the two).

    Attributes:
        name: Generator name: hover, step, circle, helix, figure8, fig7 (or a plugin's).
        params: The generator's keyword parameters, SI units (or options of the waypoint
            spline).
        waypoints: Waypoints in time order.
    """

    name: str | None = None
    params: dict[str, Any] = {}
    waypoints: list[WaypointMsg] | None = None


class TakeoffRequest(CommandRequest, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Take off and hover.

    Attributes:
        height: Hover height, m: the z of the hover point (the ground is z = 0).
    """

    height: float = 1.0


class PlantRequest(CommandRequest, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Switch the plant (only while disarmed).

    Attributes:
        plant: ``"sim"`` or ``"mavlink"`` (or a plugin's plant).
    """

    plant: str


class ControllerRequest(CommandRequest, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Choose the controller that flies (only while disarmed).

    Attributes:
        name: ``smc``, ``smc-pid``, ``pid`` or a controller plugin's name (the config's
            ``controllers`` lists them).
        params: A plugin's parameters by name (built-ins take none: tune them with
            ``gains``).
    """

    name: str
    params: dict[str, Any] = {}


class PlantOptionMsg(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """One plant plugin to switch on.

    Attributes:
        name: The plant plugin's name (the config's ``plant_options`` lists them).
        params: Its parameters by name; its clock starts when it is switched on.
    """

    name: str
    params: dict[str, Any] = {}


class PlantOptionsRequest(CommandRequest, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Replace the plant plugins pushing the sim vehicle (any state; sim plant only).

    Attributes:
        options: The plugins to fly with from now on, at most 8 (empty: none).
    """

    options: list[PlantOptionMsg] = []


ReplayAction = Literal["pause", "resume", "seek", "speed", "info"]


class ReplayRequest(CommandRequest, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Control a replay (a query on ``gcs/ID/replay``, answered by ``gcs replay``).

    Attributes:
        action: ``pause``, ``resume``, ``seek`` (to ``t``), ``speed`` (to ``speed``) or
            ``info`` (change nothing, report).
        t: For ``seek``: the recorded controller clock to go to, s (clamped to the file).
        speed: For ``speed``: playback speed, 0.05 to 50 (1 is real time).
    """

    action: ReplayAction = "info"
    t: float | None = None
    speed: float | None = None


REQUEST_TYPES: Final[Mapping[str, type[CommandRequest]]] = types.MappingProxyType(
    {
        "gains": GainsRequest,
        "trajectory": TrajectoryRequest,
        "arm": SimpleRequest,
        "disarm": SimpleRequest,
        "takeoff": TakeoffRequest,
        "land": SimpleRequest,
        "hold": SimpleRequest,
        "start": SimpleRequest,
        "estop": SimpleRequest,
        "plant": PlantRequest,
        "reset": SimpleRequest,
        "controller": ControllerRequest,
        "plant_options": PlantOptionsRequest,
    }
)
"""Request struct of each command name (read-only; same names as ``keys.COMMAND_NAMES``)."""


class Reply(msgspec.Struct, kw_only=True, frozen=True):
    """A command's reply, decoded. On the wire it is flat: ``{"ok": true, ...data}``.

    Attributes:
        ok: Whether the command was accepted.
        error: Why not, one line (only when ``ok`` is false).
        data: The other fields of the reply.
    """

    ok: bool
    error: str | None = None
    data: dict[str, Any] = {}


# --------------------------------------------------------------------------- encoding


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


_TYPE_WORDS: Final = {
    "float": "a number",
    "int": "an integer",
    "str": "a string",
    "bool": "true or false",
    "null": "null",
    "object": "an object",
    "array": "an array",
}
_SEGMENT = re.compile(r"\.([^.\[]+)|\[(\d+)\]|\[(\.\.\.)\]")
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def _json_type(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float"
    if isinstance(value, str):
        return "str"
    if isinstance(value, list):
        return "array"
    return "object"


def _show(value: Any) -> str:
    text = repr(value) if isinstance(value, str) else json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _resolve(raw: Any, segments: list[tuple[str, str, str]], shown: str, want: Any) -> Any:
    """Finds (shown path, value) at ``segments`` in ``raw`` for which ``want(value)`` holds.

    A ``[...]`` segment (msgspec's "some key of a dict") tries each key in order.
    """
    if not segments:
        return (shown, raw) if want(raw) else None
    (name, index, anykey), rest = segments[0], segments[1:]
    if name:
        if isinstance(raw, dict) and name in raw:
            return _resolve(raw[name], rest, f"{shown}.{name}" if shown else name, want)
        return None
    if index:
        i = int(index)
        if isinstance(raw, list) and i < len(raw):
            return _resolve(raw[i], rest, f"{shown}[{i}]", want)
        return None
    if anykey and isinstance(raw, dict):
        for key, item in raw.items():
            sub = f"{shown}.{key}" if _IDENT.fullmatch(key) else f"{shown}[{key!r}]"
            found = _resolve(item, rest, sub, want)
            if found is not None:
                return found
    return None


def _out_of_range(value: Any) -> bool:
    if isinstance(value, float):
        return not math.isfinite(value)
    return isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 2**63


def _explain_validation(text: str, data: bytes) -> str:
    """Turns msgspec's ``Expected `float`, got `str` - at `$.height``` into one plain line."""
    problem, _, at = text.partition(" - at `")
    path = at.rstrip("`") or "$"
    segments: list[tuple[str, str, str]] = [
        (m.group(1) or "", m.group(2) or "", m.group(3) or "") for m in _SEGMENT.finditer(path[1:])
    ]
    try:
        raw: Any = json.loads(data)
    except ValueError:
        raw = None

    def find(want: Any) -> tuple[str, Any] | None:
        found: tuple[str, Any] | None = _resolve(raw, segments, "", want)
        return found

    def fallback_path() -> str:
        return path[1:].lstrip(".").replace("[...]", ".<key>")

    m = re.fullmatch(r"Expected `([^`]+)`, got `([^`]+)`", problem)
    if m is not None:
        expected, got = m.groups()
        if not segments and expected == "object":
            return "payload must be a JSON object"
        words = " or ".join(_TYPE_WORDS.get(w, w) for w in expected.split(" | "))
        hit = find(lambda v: _json_type(v) == got)
        if hit is not None:
            return f"{hit[0]} must be {words}, got {_show(hit[1])}"
        return f"{fallback_path()} must be {words}, got {_TYPE_WORDS.get(got, got)}"
    m = re.fullmatch(r"Expected `array` of length (\d+)", problem)
    if m is not None:
        hit = find(lambda v: True)
        got_text = f", got {_show(hit[1])}" if hit is not None else ""
        where = hit[0] if hit is not None else fallback_path()
        return f"{where} must be an array of {m.group(1)} numbers{got_text}"
    if problem == "Number out of range":
        hit = find(_out_of_range)
        return f"{hit[0] if hit is not None else fallback_path()} must be finite"
    m = re.fullmatch(r"Object contains unknown field `([^`]+)`", problem)
    if m is not None:
        prefix = fallback_path()
        field = f"{prefix}.{m.group(1)}" if prefix else m.group(1)
        return f"unknown field {field!r}"
    m = re.fullmatch(r"Object missing required field `([^`]+)`", problem)
    if m is not None:
        prefix = fallback_path()
        field = f"{prefix}.{m.group(1)}" if prefix else m.group(1)
        return f"missing required field {field!r}"
    m = re.fullmatch(r"Invalid enum value (.+)", problem)
    if m is not None:
        return f"{fallback_path() or 'value'} has an invalid value {m.group(1)}"
    where = fallback_path()
    return f"{where}: {problem}" if where else problem


def _explain_json(text: str, data: bytes) -> str:
    """Turns msgspec's ``JSON is malformed: expected ':' (byte 5)`` into line and column."""
    m = re.fullmatch(r"JSON is malformed: (.*) \(byte (\d+)\)", text)
    if m is not None:
        reason, offset = m.group(1), int(m.group(2))
        if reason == "trailing characters":  # msgspec points one byte past the first one
            offset = max(offset - 1, 0)
    elif text == "Input data was truncated":
        reason, offset = "it ends too early", len(data)
    elif "UTF-8" in text:
        return "not valid JSON, it is not UTF-8 text"
    else:
        return f"not valid JSON, {text[:1].lower()}{text[1:]}"
    line = data.count(b"\n", 0, offset) + 1
    col = offset - (data.rfind(b"\n", 0, offset) + 1) + 1
    return f"not valid JSON, {reason} (line {line} col {col})"


def _decode(cls: type[_M], data: bytes, what: str, error: type[BadMessage]) -> _M:
    try:
        msg = _decoder(cls).decode(data)
    except RecursionError:
        raise error(f"{what}: payload nests too deep") from None
    except msgspec.ValidationError as exc:
        try:
            explained = _explain_validation(str(exc), data)
        except RecursionError:
            explained = "payload nests too deep"
        raise error(f"{what}: {explained}") from None
    except msgspec.DecodeError as exc:
        raise error(f"{what}: {_explain_json(str(exc), data)}") from None
    schema = getattr(msg, "schema", SCHEMA)
    if schema != SCHEMA:
        raise error(f"{what}: schema {schema} is not supported (this side speaks {SCHEMA})")
    return msg


def _decode_published(cls: type[_M], payload: Payload, what: str) -> _M:
    data = _as_bytes(payload)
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
    """Decodes a :class:`Heartbeat` payload.

    Raises:
        BadMessage: One line naming the field.
    """
    return _decode_published(Heartbeat, payload, "heartbeat")


def decode_pose(payload: Payload) -> Pose:
    """Decodes a mocap :class:`Pose` payload.

    Raises:
        BadMessage: One line naming the field.
    """
    return _decode_published(Pose, payload, "pose")


def decode_request(name: str, payload: Payload) -> CommandRequest:
    """Decodes the payload of a query on ``gcs/ID/cmd/NAME`` into its request struct.

    An empty payload (or none) stands for ``{}``: fine for the commands whose fields all
    have defaults. The bus checks shape and types only; the controller checks ranges and
    states, and refuses in its reply.

    Args:
        name: The command name, a key of :data:`REQUEST_TYPES`.
        payload: JSON bytes, a ``zenoh.ZBytes`` or None.

    Raises:
        BadRequest: One line naming the command and the field, e.g.
            ``takeoff: height must be a number, got 'high'``.
    """
    cls = REQUEST_TYPES.get(name)
    if cls is None:
        raise BadRequest(f"unknown command {name!r}; choose from {', '.join(REQUEST_TYPES)}")
    data = _as_bytes(payload)
    if not data.strip():
        data = b"{}"
    req = _decode(cls, data, name, BadRequest)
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
    bad = _nonfinite_path(req, "")
    if bad is not None:  # msgspec refuses 1e999 already; kept as a guard
        raise BadRequest(f"{name}: {bad} must be finite")
    return req


def decode_replay_request(payload: Payload) -> ReplayRequest:
    """Decodes the payload of a query on ``gcs/ID/replay`` (empty stands for ``info``).

    Raises:
        BadRequest: One line naming the field, e.g. ``replay: seek needs t``.
    """
    data = _as_bytes(payload)
    if not data.strip():
        data = b"{}"
    req = _decode(ReplayRequest, data, "replay", BadRequest)
    if req.action == "seek" and req.t is None:
        raise BadRequest("replay: seek needs t (the recorded controller clock, s)")
    if req.action == "speed":
        if req.speed is None:
            raise BadRequest("replay: speed needs speed (0.05 to 50)")
        if not 0.05 <= req.speed <= 50.0:
            raise BadRequest(f"replay: speed must be in [0.05, 50], got {req.speed:g}")
    return req


def decode_reply(payload: Payload) -> Reply:
    """Decodes a command's reply.

    Raises:
        BadMessage: If it is not ``{"ok": bool, ...}`` with a string ``error`` when not ok.
    """
    data = _as_bytes(payload)
    try:
        body = msgspec.json.decode(data)
    except msgspec.DecodeError as exc:
        raise BadMessage(f"reply: {_explain_json(str(exc), data)}") from None
    except msgspec.ValidationError as exc:
        raise BadMessage(f"reply: {_explain_validation(str(exc), data)}") from None
    if not isinstance(body, dict):
        raise BadMessage("reply: payload must be a JSON object")
    ok = body.pop("ok", None)
    if not isinstance(ok, bool):
        raise BadMessage(f"reply: ok must be true or false, got {_show(ok)}")
    error = body.pop("error", None)
    if not ok and not isinstance(error, str):
        raise BadMessage(f"reply: error must be a string when ok is false, got {_show(error)}")
    if ok and error is not None:
        raise BadMessage("reply: error must be absent when ok is true")
    return Reply(ok=ok, error=error, data=body)


# --------------------------------------------------------------------------- benchmark


def _sample_arrays() -> tuple[npt.NDArray[np.float64], ...]:
    state = np.zeros(12)
    state[0:3] = (0.5012, -0.0021, 0.9987)
    state[3:6] = (0.0132, 0.3141, -0.0004)
    state[6:9] = (0.0123, -0.0087, 0.0011)
    ref = np.zeros(12)
    ref[0:3] = (0.5, 0.0, 1.0)
    ref[3:6] = (0.0, 0.314159, 0.0)
    ref[6:9] = (-0.197392, 0.0, 0.0)
    s = np.array([0.0155, 0.3099, -0.0030, 0.0022])
    cmd = np.array([0.0121, -0.0201, 0.0, 4.9031, 0.0])
    return state, ref, s, cmd


def bench_encode(*, calls: int = 20000) -> dict[str, float]:
    """Times :func:`encode_telemetry` and :func:`decode_telemetry` (for ``gcs bench bus``).

    Args:
        calls: Timed calls of each, >= 100.

    Returns:
        ``encode_telemetry_us`` / ``decode_telemetry_us`` (medians), their ``_p99_us``,
        and ``telemetry_bytes`` (size of one sample).
    """
    if isinstance(calls, bool) or not isinstance(calls, int) or calls < 100:
        raise ValueError(f"bench calls must be an integer >= 100, got {calls!r}")
    state, ref, s, cmd = _sample_arrays()

    def enc() -> bytes:
        return encode_telemetry(
            vehicle="qd1",
            seq=1234,
            t=10.283,
            state=state,
            ref=ref,
            s=s,
            cmd=cmd,
            flight_state="tracking",
            gains_rev=2,
        )

    blob = enc()
    clock = time.perf_counter_ns
    base = statistics.median(_lap(clock, lambda: None) for _ in range(2000))
    out: dict[str, float] = {"telemetry_bytes": float(len(blob))}
    for label, fn in (
        ("encode_telemetry", enc),
        ("decode_telemetry", lambda: decode_telemetry(blob)),
    ):
        for _ in range(200):
            fn()
        laps = sorted(max(_lap(clock, fn) - base, 0) / 1e3 for _ in range(calls))
        out[f"{label}_us"] = statistics.median(laps)
        out[f"{label}_p99_us"] = laps[min(len(laps) - 1, int(0.99 * len(laps)))]
    return out


def _lap(clock: Any, fn: Any) -> int:
    a: int = clock()
    fn()
    b: int = clock()
    return b - a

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

The schemas live in ``gcs.bus._schemas``, the codecs and the bounds on input in
``gcs.bus._codecs``, and the rewriting of msgspec's error text in ``gcs.bus._explain``;
this module is their public face.
"""

from gcs.bus._codecs import MAX_NAME_CHARS as MAX_NAME_CHARS
from gcs.bus._codecs import MAX_PUBLISHED_BYTES as MAX_PUBLISHED_BYTES
from gcs.bus._codecs import MAX_REQUEST_BYTES as MAX_REQUEST_BYTES
from gcs.bus._codecs import MAX_STRING_CHARS as MAX_STRING_CHARS
from gcs.bus._codecs import Payload as Payload
from gcs.bus._codecs import decode_config as decode_config
from gcs.bus._codecs import decode_event as decode_event
from gcs.bus._codecs import decode_heartbeat as decode_heartbeat
from gcs.bus._codecs import decode_pose as decode_pose
from gcs.bus._codecs import decode_replay_request as decode_replay_request
from gcs.bus._codecs import decode_reply as decode_reply
from gcs.bus._codecs import decode_request as decode_request
from gcs.bus._codecs import decode_status as decode_status
from gcs.bus._codecs import decode_telemetry as decode_telemetry
from gcs.bus._codecs import encode as encode
from gcs.bus._codecs import encode_reply as encode_reply
from gcs.bus._codecs import encode_request as encode_request
from gcs.bus._codecs import encode_telemetry as encode_telemetry
from gcs.bus._schemas import MAX_PLANT_OPTIONS as MAX_PLANT_OPTIONS
from gcs.bus._schemas import REQUEST_TYPES as REQUEST_TYPES
from gcs.bus._schemas import SCHEMA as SCHEMA
from gcs.bus._schemas import BadMessage as BadMessage
from gcs.bus._schemas import BadRequest as BadRequest
from gcs.bus._schemas import CmdMsg as CmdMsg
from gcs.bus._schemas import CommandRequest as CommandRequest
from gcs.bus._schemas import Config as Config
from gcs.bus._schemas import ControllerInfo as ControllerInfo
from gcs.bus._schemas import ControllerRequest as ControllerRequest
from gcs.bus._schemas import Event as Event
from gcs.bus._schemas import EventKind as EventKind
from gcs.bus._schemas import GainsRequest as GainsRequest
from gcs.bus._schemas import Heartbeat as Heartbeat
from gcs.bus._schemas import LoopMsg as LoopMsg
from gcs.bus._schemas import OperatorConfig as OperatorConfig
from gcs.bus._schemas import PlantOptionMsg as PlantOptionMsg
from gcs.bus._schemas import PlantOptionsRequest as PlantOptionsRequest
from gcs.bus._schemas import PlantRequest as PlantRequest
from gcs.bus._schemas import Pose as Pose
from gcs.bus._schemas import RefMsg as RefMsg
from gcs.bus._schemas import ReplayRequest as ReplayRequest
from gcs.bus._schemas import Reply as Reply
from gcs.bus._schemas import RmseMsg as RmseMsg
from gcs.bus._schemas import SimpleRequest as SimpleRequest
from gcs.bus._schemas import StartRequest as StartRequest
from gcs.bus._schemas import StateMsg as StateMsg
from gcs.bus._schemas import Status as Status
from gcs.bus._schemas import TakeoffRequest as TakeoffRequest
from gcs.bus._schemas import Telemetry as Telemetry
from gcs.bus._schemas import TrajectoryInfo as TrajectoryInfo
from gcs.bus._schemas import TrajectoryRequest as TrajectoryRequest
from gcs.bus._schemas import WaypointMsg as WaypointMsg

__all__ = [
    "MAX_NAME_CHARS",
    "MAX_PLANT_OPTIONS",
    "MAX_PUBLISHED_BYTES",
    "MAX_REQUEST_BYTES",
    "MAX_STRING_CHARS",
    "REQUEST_TYPES",
    "SCHEMA",
    "BadMessage",
    "BadRequest",
    "CmdMsg",
    "CommandRequest",
    "Config",
    "ControllerInfo",
    "ControllerRequest",
    "Event",
    "EventKind",
    "GainsRequest",
    "Heartbeat",
    "LoopMsg",
    "OperatorConfig",
    "Payload",
    "PlantOptionMsg",
    "PlantOptionsRequest",
    "PlantRequest",
    "Pose",
    "RefMsg",
    "ReplayRequest",
    "Reply",
    "RmseMsg",
    "SimpleRequest",
    "StartRequest",
    "StateMsg",
    "Status",
    "TakeoffRequest",
    "Telemetry",
    "TrajectoryInfo",
    "TrajectoryRequest",
    "WaypointMsg",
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

"""The Zenoh bus: key expressions, message schemas, and session configuration.

This layer sits below the controller and the UI. It imports nothing else of ``gcs`` (so a
user's script or the UI loads it without the compiled core). The wire protocol, for
users' own scripts, is described in ``docs/protocol.md``.
"""

from gcs.bus import keys as keys
from gcs.bus.history import EVENT_HISTORY as EVENT_HISTORY
from gcs.bus.history import declare_event_publisher as declare_event_publisher
from gcs.bus.history import declare_event_subscriber as declare_event_subscriber
from gcs.bus.messages import REQUEST_TYPES as REQUEST_TYPES
from gcs.bus.messages import SCHEMA as SCHEMA
from gcs.bus.messages import BadMessage as BadMessage
from gcs.bus.messages import BadRequest as BadRequest
from gcs.bus.messages import CmdMsg as CmdMsg
from gcs.bus.messages import CommandRequest as CommandRequest
from gcs.bus.messages import Config as Config
from gcs.bus.messages import ControllerRequest as ControllerRequest
from gcs.bus.messages import Event as Event
from gcs.bus.messages import GainsRequest as GainsRequest
from gcs.bus.messages import Heartbeat as Heartbeat
from gcs.bus.messages import LoopMsg as LoopMsg
from gcs.bus.messages import PlantOptionsRequest as PlantOptionsRequest
from gcs.bus.messages import PlantRequest as PlantRequest
from gcs.bus.messages import Pose as Pose
from gcs.bus.messages import RefMsg as RefMsg
from gcs.bus.messages import ReplayRequest as ReplayRequest
from gcs.bus.messages import Reply as Reply
from gcs.bus.messages import RmseMsg as RmseMsg
from gcs.bus.messages import SimpleRequest as SimpleRequest
from gcs.bus.messages import StartRequest as StartRequest
from gcs.bus.messages import StateMsg as StateMsg
from gcs.bus.messages import Status as Status
from gcs.bus.messages import TakeoffRequest as TakeoffRequest
from gcs.bus.messages import Telemetry as Telemetry
from gcs.bus.messages import TrajectoryInfo as TrajectoryInfo
from gcs.bus.messages import TrajectoryRequest as TrajectoryRequest
from gcs.bus.messages import WaypointMsg as WaypointMsg
from gcs.bus.messages import decode_config as decode_config
from gcs.bus.messages import decode_event as decode_event
from gcs.bus.messages import decode_heartbeat as decode_heartbeat
from gcs.bus.messages import decode_pose as decode_pose
from gcs.bus.messages import decode_replay_request as decode_replay_request
from gcs.bus.messages import decode_reply as decode_reply
from gcs.bus.messages import decode_request as decode_request
from gcs.bus.messages import decode_status as decode_status
from gcs.bus.messages import decode_telemetry as decode_telemetry
from gcs.bus.messages import encode as encode
from gcs.bus.messages import encode_reply as encode_reply
from gcs.bus.messages import encode_request as encode_request
from gcs.bus.messages import encode_telemetry as encode_telemetry
from gcs.bus.session import BusError as BusError
from gcs.bus.session import check_endpoint as check_endpoint
from gcs.bus.session import default_config as default_config
from gcs.bus.session import free_tcp_port as free_tcp_port
from gcs.bus.session import load_config as load_config
from gcs.bus.session import open_session as open_session
from gcs.bus.session import session_scope as session_scope

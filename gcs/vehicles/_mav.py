"""pymavlink loading and the MAVLink facts both ends of the link share.

pymavlink picks its wire version and dialect from the environment when ``mavutil`` is
first imported, so :func:`mavutil` sets ``MAVLINK20`` and ``MAVLINK_DIALECT`` and imports
it on first use, never at import of this package (the core and the sim never load it).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import os
import struct
from typing import Any, Literal

__all__ = [
    "ARDUPILOT",
    "ATTITUDE_TYPE_MASK",
    "DIALECT",
    "PX4",
    "AutopilotKind",
    "AutopilotProfile",
    "ParamRequirement",
    "decode_param",
    "encode_param",
    "load_signing_key",
    "mavutil",
    "profile",
]

AutopilotKind = Literal["px4", "ardupilot"]
DIALECT = "ardupilotmega"  # a superset of common: ODOMETRY, ATT_POS_MOCAP, STATUSTEXT …

# SET_ATTITUDE_TARGET type mask: bits 0-2 ignore the body roll, pitch and yaw rates. 7 sends
# a quaternion and thrust only; ArduPilot rejects a quaternion mixed with a yaw rate (mask 3)
# and resets GUIDED (docs/architecture.md, measured on its SITL).
ATTITUDE_TYPE_MASK = 7

# MAVLink enum values used here (from the common dialect), so the pure parts need no import.
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
FORCE_DISARM = 21196.0  # param2 of ARM_DISARM: disarm even in the air (both firmwares)
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_QUADROTOR = 2
MAV_TYPE_GCS = 6
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_STATE_CRITICAL = 5
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_BODY_FRD = 12

RESULT_NAMES = {
    0: "ACCEPTED",
    1: "TEMPORARILY_REJECTED",
    2: "DENIED",
    3: "UNSUPPORTED",
    4: "FAILED",
    5: "IN_PROGRESS",
    6: "CANCELLED",
}


def mavutil() -> Any:
    """pymavlink's ``mavutil``, loaded for MAVLink 2 and the ardupilotmega dialect."""
    os.environ["MAVLINK20"] = "1"
    os.environ["MAVLINK_DIALECT"] = DIALECT
    return importlib.import_module("pymavlink.mavutil")


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4's HEARTBEAT custom_mode: main mode in bits 16-23, sub mode in bits 24-31."""
    return (main << 16) | (sub << 24)


@dataclasses.dataclass(frozen=True)
class ParamRequirement:
    """A parameter the autopilot must hold before the controller arms it.

    Attributes:
        name: Parameter id (at most 16 characters).
        kind: ``int`` or ``float``.
        bits: For ``int``: the bits that must be set (the value sent is current | bits).
        value: For ``float``: the value set when the current one is outside [lo, hi].
        lo: Lowest acceptable float value.
        hi: Highest acceptable float value.
        why: One line for the operator.
    """

    name: str
    kind: Literal["int", "float"]
    bits: int = 0
    value: float = 0.0
    lo: float = 0.0
    hi: float = 0.0
    why: str = ""

    def satisfied(self, current: float) -> bool:
        """Whether ``current`` already meets the requirement."""
        if self.kind == "int":
            return (int(current) & self.bits) == self.bits
        return self.lo <= current <= self.hi

    def wanted(self, current: float) -> float:
        """The value to set, given the current one."""
        if self.kind == "int":
            return float(int(current) | self.bits)
        return self.value


@dataclasses.dataclass(frozen=True)
class AutopilotProfile:
    """What one autopilot firmware needs on the wire.

    Attributes:
        kind: ``px4`` or ``ardupilot``.
        autopilot_id: MAV_AUTOPILOT in its HEARTBEAT.
        attitude_mode: custom_mode of the mode that takes attitude targets.
        attitude_mode_name: Its name.
        set_mode_params: param2, param3 of MAV_CMD_DO_SET_MODE for that mode.
        params: Parameters checked (and set) before arming.
        stream_before_mode_s: Setpoints streamed before asking for the mode, s.
        bytewise_params: PX4 sends integer parameters byte-wise in the float field;
            ArduPilot casts them.
        loss_modes: custom_modes the autopilot's own setpoint-loss failsafe flies (PX4's
            offboard-loss Hold or Land); armed in one of them with its failsafe on (HEARTBEAT
            MAV_STATE_CRITICAL), the vehicle was ours when its stream stopped, and a
            restarted controller takes it back (empty: the firmware keeps its attitude
            mode, as ArduPilot's GUID_TIMEOUT does).
    """

    kind: AutopilotKind
    autopilot_id: int
    attitude_mode: int
    attitude_mode_name: str
    set_mode_params: tuple[float, float]
    params: tuple[ParamRequirement, ...]
    stream_before_mode_s: float
    bytewise_params: bool
    loss_modes: tuple[int, ...] = ()


PX4_OBL_LAND = 4.0  # COM_OBL_RC_ACT: Land mode
PX4_OBL_HOLD = 5.0  # COM_OBL_RC_ACT: Hold mode

PX4 = AutopilotProfile(
    kind="px4",
    autopilot_id=MAV_AUTOPILOT_PX4,
    attitude_mode=px4_custom_mode(6),  # OFFBOARD
    attitude_mode_name="OFFBOARD",
    set_mode_params=(6.0, 0.0),
    params=(
        ParamRequirement(
            "COM_RCL_EXCEPT",
            "int",
            bits=4,
            why="bit 2: no RC-loss failsafe in offboard (the Hummingbird flies without RC)",
        ),
        ParamRequirement(
            "COM_OF_LOSS_T",
            "float",
            value=1.0,
            lo=0.1,
            hi=2.0,
            why="offboard-loss timeout, s: short, so PX4's own failsafe takes over soon",
        ),
        ParamRequirement(
            "COM_OBL_RC_ACT",
            "float",  # an INT32 on PX4: compared and set as a value (4 or 5)
            value=PX4_OBL_HOLD,
            lo=PX4_OBL_LAND,
            hi=PX4_OBL_HOLD,
            why="offboard-loss action: Hold (or Land), not the stock Position mode, which "
            "without RC falls back to Return and climbs to RTL_DESCEND_ALT (10 m) indoors",
        ),
    ),
    stream_before_mode_s=1.2,  # PX4 accepts OFFBOARD after > 1 s of setpoints at > 2 Hz
    bytewise_params=True,
    loss_modes=(px4_custom_mode(4, 3), px4_custom_mode(4, 6)),  # AUTO.LOITER, AUTO.LAND
)

ARDUPILOT = AutopilotProfile(
    kind="ardupilot",
    autopilot_id=MAV_AUTOPILOT_ARDUPILOTMEGA,
    attitude_mode=20,  # GUIDED_NOGPS
    attitude_mode_name="GUIDED_NOGPS",
    set_mode_params=(20.0, 0.0),
    params=(
        ParamRequirement(
            "GUID_OPTIONS",
            "int",
            bits=8,
            why="bit 3: the thrust field is thrust, not a climb-rate demand",
        ),
        ParamRequirement(
            "GUID_TIMEOUT",
            "float",
            value=0.5,
            lo=0.1,
            hi=1.0,
            why="setpoint-loss timeout, s: a silent controller (a restart) hands over to "
            "ArduPilot's own altitude hold in 0.5 s, not 3 s of the last thrust",
        ),
    ),
    stream_before_mode_s=0.0,
    bytewise_params=False,
)


def profile(kind: str) -> AutopilotProfile:
    """The profile of ``px4`` or ``ardupilot``."""
    if kind == "px4":
        return PX4
    if kind == "ardupilot":
        return ARDUPILOT
    raise ValueError(f"autopilot must be px4 or ardupilot, got {kind!r}")


def encode_param(value: float, param_type: int, *, bytewise: bool) -> float:
    """The float that carries ``value`` in PARAM_SET / PARAM_VALUE."""
    if param_type == MAV_PARAM_TYPE_INT32 and bytewise:
        return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
    return float(value)


def decode_param(raw: float, param_type: int, *, bytewise: bool) -> float:
    """The value carried by a PARAM_VALUE's float field."""
    if param_type == MAV_PARAM_TYPE_INT32 and bytewise:
        return float(struct.unpack("<i", struct.pack("<f", raw))[0])
    return float(raw)


def load_signing_key(path: str) -> bytes:
    """The 32-byte MAVLink 2 signing key in file ``path``: 64 hex digits, or a passphrase
    (its SHA-256, as MAVProxy's ``signing setup`` makes it).

    Raises:
        ValueError: One line naming the file, when it cannot be read or is empty.
    """
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read(4096).strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"signing key file {path!r}: cannot read it ({exc})") from None
    if not text:
        raise ValueError(f"signing key file {path!r}: empty (64 hex digits or a passphrase)")
    if len(text) == 64:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    return hashlib.sha256(text.encode()).digest()

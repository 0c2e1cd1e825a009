"""What each message from the vehicle does to the link's view of it: a table of handlers.

A handler is a pure function of the view, the message and the arrival time, returning what
the loop must hear (an event) or where a pose goes; the receiver thread calls it under the
link's lock. Messages are read by attribute, so tests pass plain namespaces.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from gcs.core.frames import quat_to_euler
from gcs.vehicles import _mav
from gcs.vehicles._events import LinkEvent
from gcs.vehicles._sequence import command_name
from gcs.vehicles.health import (
    EstimatorHealth,
    ekf_status_health,
    estimator_status_health,
    severity_name,
)

__all__ = ["HANDLERS", "PoseFix", "VehicleView"]


@dataclasses.dataclass
class VehicleView:
    """What the receiver last heard from the vehicle (guarded by the link's lock).

    Attributes:
        heartbeat_ns: Arrival of the last autopilot HEARTBEAT, monotonic ns.
        last_rx_ns: Arrival of the last message read, monotonic ns.
        armed: The HEARTBEAT's armed flag.
        custom_mode: The HEARTBEAT's custom mode (-1: none yet).
        system_status: The HEARTBEAT's MAV_STATE.
        params: PARAM_VALUEs by name: (value, MAV_PARAM_TYPE).
        acks: COMMAND_ACK results by command, oldest first, taken by the loop.
        roll_pitch_yaw: The last ATTITUDE, NED/FRD, rad.
        named: NAMED_VALUE_INT values by name.
        odometry_seen: An ODOMETRY arrived (then LOCAL_POSITION_NED is not a pose).
        landed_state: EXTENDED_SYS_STATE's MAV_LANDED_STATE, or None.
        arrivals: Messages read, by name (the rate meter differences them).
        sys_status: The last SYS_STATUS fields the health view uses.
        battery_status: The last BATTERY_STATUS of battery 0: ``current_ca`` (cA, -1
            unknown), ``remaining`` (%, -1 unknown), and ``ns``, its arrival.
        estimator: EKF_STATUS_REPORT or ESTIMATOR_STATUS, reduced (None: none yet).
        estimator_ns: Its arrival, monotonic ns.
        needs_position: The controller flies on the vehicle's own pose (an estimator
            without horizontal position is then bad).
        rc_rssi: RC_CHANNELS ``rssi`` (0-254, 255 unknown), or None.
        gps: GPS_RAW_INT ``fix_type`` and ``satellites_visible``, or None.
    """

    bytewise_params: bool = False
    autopilot_component: int = 1
    heartbeat_ns: int | None = None
    last_rx_ns: int | None = None
    armed: bool = False
    custom_mode: int = -1
    system_status: int = 0
    params: dict[str, tuple[float, int]] = dataclasses.field(default_factory=dict)
    acks: list[tuple[int, int]] = dataclasses.field(default_factory=list)
    roll_pitch_yaw: tuple[float, float, float] | None = None
    named: dict[str, int] = dataclasses.field(default_factory=dict)
    odometry_seen: bool = False
    landed_state: int | None = None
    arrivals: dict[str, int] = dataclasses.field(default_factory=dict)
    sys_status: dict[str, int] = dataclasses.field(default_factory=dict)
    battery_status: dict[str, int] = dataclasses.field(default_factory=dict)
    estimator: EstimatorHealth | None = None
    estimator_ns: int = 0
    needs_position: bool = False
    rc_rssi: int | None = None
    gps: tuple[int, int] | None = None


@dataclasses.dataclass(frozen=True)
class PoseFix:
    """The vehicle's own pose: position NED, m; roll, pitch, yaw NED/FRD, rad; its stamp, s."""

    ned: tuple[float, float, float]
    rpy: tuple[float, float, float]
    stamp_s: float


Outcome = LinkEvent | PoseFix | None
Handler = Callable[[VehicleView, Any, int], Outcome]


def _heartbeat(view: VehicleView, msg: Any, now_ns: int) -> Outcome:
    if msg.get_srcComponent() != view.autopilot_component:
        return None  # a camera or gimbal on the same system: not the autopilot
    view.heartbeat_ns = now_ns
    view.armed = bool(msg.base_mode & _mav.MAV_MODE_FLAG_SAFETY_ARMED)
    view.custom_mode = int(msg.custom_mode)
    view.system_status = int(msg.system_status)
    return None


def _param_value(view: VehicleView, msg: Any, now_ns: int) -> Outcome:
    ptype = int(msg.param_type)
    value = _mav.decode_param(float(msg.param_value), ptype, bytewise=view.bytewise_params)
    view.params[str(msg.param_id)] = (value, ptype)
    return None


def _command_ack(view: VehicleView, msg: Any, now_ns: int) -> Outcome:
    command, result = int(msg.command), int(msg.result)
    if len(view.acks) < 64:  # the loop takes them each tick; a flood of acks is dropped
        view.acks.append((command, result))
    if command == _mav.MAV_CMD_SET_MESSAGE_INTERVAL:
        return None  # one per message asked for: the stream check reports on them
    return LinkEvent(
        "info",
        "command_ack",
        f"{command_name(command)}: {_mav.RESULT_NAMES.get(result, str(result))}",
        {"command": command, "result": result},
    )


def _statustext(view: VehicleView, msg: Any, now_ns: int) -> Outcome:
    severity = int(msg.severity)
    return LinkEvent(
        "info",
        "statustext",
        str(msg.text),
        {"severity": severity, "severity_name": severity_name(severity)},
    )


def _named_value_int(view: VehicleView, msg: Any, now_ns: int) -> Outcome:
    view.named[str(msg.name)] = int(msg.value)
    return None


def _extended_sys_state(view: VehicleView, msg: Any, now_ns: int) -> Outcome:
    view.landed_state = int(msg.landed_state)
    return None


def _sys_status(view: VehicleView, msg: Any, now_ns: int) -> Outcome:
    view.sys_status = {
        "present": int(msg.onboard_control_sensors_present),
        "enabled": int(msg.onboard_control_sensors_enabled),
        "health": int(msg.onboard_control_sensors_health),
        "battery_mv": int(msg.voltage_battery),
        "current_ca": int(msg.current_battery),
        "remaining": int(msg.battery_remaining),
    }
    return None


def _battery_status(view: VehicleView, msg: Any, now_ns: int) -> Outcome:
    if int(msg.id) != 0:
        return None  # a second pack (or a smart battery's other cells): not the main one
    view.battery_status = {
        "current_ca": int(msg.current_battery),
        "remaining": int(msg.battery_remaining),
        "ns": now_ns,
    }
    return None


def _ekf_status_report(view: VehicleView, msg: Any, now_ns: int) -> Outcome:
    view.estimator = ekf_status_health(
        int(msg.flags),
        float(msg.velocity_variance),
        float(msg.pos_horiz_variance),
        float(msg.pos_vert_variance),
        float(msg.compass_variance),
        needs_position=view.needs_position,
    )
    view.estimator_ns = now_ns
    return None


def _estimator_status(view: VehicleView, msg: Any, now_ns: int) -> Outcome:
    view.estimator = estimator_status_health(
        int(msg.flags),
        float(msg.vel_ratio),
        float(msg.pos_horiz_ratio),
        float(msg.pos_vert_ratio),
        float(msg.mag_ratio),
        needs_position=view.needs_position,
    )
    view.estimator_ns = now_ns
    return None


def _rc_channels(view: VehicleView, msg: Any, now_ns: int) -> Outcome:
    view.rc_rssi = int(msg.rssi)
    return None


def _gps_raw_int(view: VehicleView, msg: Any, now_ns: int) -> Outcome:
    view.gps = (int(msg.fix_type), int(msg.satellites_visible))
    return None


def _attitude(view: VehicleView, msg: Any, now_ns: int) -> Outcome:
    view.roll_pitch_yaw = (float(msg.roll), float(msg.pitch), float(msg.yaw))
    return None


def _local_position(view: VehicleView, msg: Any, now_ns: int) -> Outcome:
    if view.odometry_seen or view.roll_pitch_yaw is None:
        return None
    ned = (float(msg.x), float(msg.y), float(msg.z))
    return PoseFix(ned, view.roll_pitch_yaw, msg.time_boot_ms / 1e3)


def _odometry(view: VehicleView, msg: Any, now_ns: int) -> Outcome:
    view.odometry_seen = True
    rpy = quat_to_euler(*(float(v) for v in msg.q))
    return PoseFix((float(msg.x), float(msg.y), float(msg.z)), rpy, msg.time_usec / 1e6)


def _ignore(view: VehicleView, msg: Any, now_ns: int) -> Outcome:
    return None  # read (so not "unread"), nothing to keep


HANDLERS: dict[str, Handler] = {
    "HEARTBEAT": _heartbeat,
    "PARAM_VALUE": _param_value,
    "COMMAND_ACK": _command_ack,
    "STATUSTEXT": _statustext,
    "NAMED_VALUE_INT": _named_value_int,
    "EXTENDED_SYS_STATE": _extended_sys_state,
    "SYS_STATUS": _sys_status,
    "ATTITUDE": _attitude,
    "LOCAL_POSITION_NED": _local_position,
    "ODOMETRY": _odometry,
    "BATTERY_STATUS": _battery_status,
    "EKF_STATUS_REPORT": _ekf_status_report,
    "ESTIMATOR_STATUS": _estimator_status,
    "RC_CHANNELS": _rc_channels,
    "GPS_RAW_INT": _gps_raw_int,
    "ATTITUDE_TARGET": _ignore,
    "TIMESYNC": _ignore,
}
"""The messages the link reads; any other type from the vehicle is counted as unread."""

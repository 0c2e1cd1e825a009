"""A MAVLink vehicle emulator: behaves on the wire like PX4 or ArduPilot and flies the core's
autopilot model (paper eq 11 + eq 13) underneath.

It answers what a real autopilot answers: HEARTBEAT at 1 Hz, arming and disarming with
COMMAND_ACK, mode changes with their preconditions (PX4 takes OFFBOARD only after more than
a second of setpoints at over 2 Hz; ArduPilot takes GUIDED_NOGPS), PARAM_VALUE for
PARAM_REQUEST_READ and PARAM_SET, STATUSTEXT for what an operator should read, and
SET_ATTITUDE_TARGET as each firmware reads it (ArduPilot: type mask 7 or 0 only, thrust a
climb-rate demand unless GUID_OPTIONS bit 3 is set). It streams ATTITUDE,
LOCAL_POSITION_NED and ODOMETRY at its rate, and does the firmware's own thing when the
setpoints stop: PX4 after COM_OF_LOSS_T holds (AUTO.LOITER, when COM_OBL_RC_ACT is 5 as
the controller sets it) or else lands, ArduPilot levels and holds altitude after
GUID_TIMEOUT.

Test hooks (real signals, no back door in the protocol): SIGUSR1 stops the pose stream
(ATTITUDE, LOCAL_POSITION_NED, ODOMETRY) as a mocap or estimator outage would; SIGUSR2
resumes it. Once a second it sends NAMED_VALUE_INT ``mocap_rx`` (ATT_POS_MOCAP and
VISION_POSITION_ESTIMATE received) and ``bad_rx`` (frames it could not parse).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import select
import threading
import time
from typing import Any

import numpy as np

from gcs.core.frames import (
    body_rates_flu,
    enu_to_ned,
    euler_enu_to_ned,
    euler_ned_to_enu,
    euler_to_quat,
    quat_to_euler,
    wrap_angle,
)
from gcs.core.layout import CMD_SIZE, PHI, PSI, STATE_SIZE, THETA, VX, VY, VZ, X, Y, Z
from gcs.core.vehicle_model import VehicleModel
from gcs.vehicles import _mav
from gcs.vehicles._frames import ThrustMap

__all__ = ["EmulatorConfig", "VehicleEmulator"]

_log = logging.getLogger(__name__)

# PX4 main/sub modes the emulator shows (px4_custom_mode.h).
PX4_POSCTL = _mav.px4_custom_mode(3)
PX4_AUTO_LAND = _mav.px4_custom_mode(4, 6)
PX4_AUTO_LOITER = _mav.px4_custom_mode(4, 3)
# ArduCopter mode numbers.
AP_STABILIZE = 0
AP_LAND = 9
YAW_KP = 4.0  # 1/s: the emulated autopilot's yaw loop, heading error to yaw rate
CLIMB_KP = 2.0  # 1/s: vertical-speed loop of the emulated land and altitude hold
PILOT_SPEED_UP = 2.5  # m/s: ArduPilot's climb rate at thrust 1.0 when thrust is a rate
PX4_LAND_SPEED = 0.7  # m/s (MPC_LAND_SPEED)
STREAM_GAP_S = 0.5  # PX4 needs setpoints at > 2 Hz: a longer gap restarts the count
SPOOL_UP_S = 2.5  # ArduPilot after arming: motors spool to spin-min before they lift
AP_LAND_DETECT_S = 1.0  # ArduPilot's landing detector: low throttle, still, this long
PX4_DISARM_LAND_S = 2.0  # PX4's COM_DISARM_LAND: disarm this long after landing

# Message ids the emulator can stream, and what each firmware streams without being asked
# (Hz): stock ArduPilot Copter nothing (its SRn_/MAVn_ rates default to 0); PX4 its
# onboard-link defaults, ODOMETRY at 30 Hz among them.
ATTITUDE, LOCAL_POSITION_NED, ODOMETRY = 30, 32, 331
POSE_IDS = frozenset({ATTITUDE, LOCAL_POSITION_NED, ODOMETRY})
SYS_STATUS, EXTENDED_SYS_STATE, EKF_STATUS_REPORT, ESTIMATOR_STATUS = 1, 245, 193, 230
GLOBAL_POSITION_INT, AHRS2, SYSTEM_TIME, VFR_HUD = 33, 178, 2, 74
BATTERY_STATUS, RC_CHANNELS, GPS_RAW_INT = 147, 65, 24
PX4_DEFAULT_HZ = {
    ODOMETRY: 30.0,
    ATTITUDE: 50.0,
    LOCAL_POSITION_NED: 30.0,
    SYS_STATUS: 1.0,
    EXTENDED_SYS_STATE: 1.0,
    ESTIMATOR_STATUS: 1.0,
    BATTERY_STATUS: 0.5,
    RC_CHANNELS: 5.0,  # sent only with an RC receiver (PX4 streams what it has)
    GPS_RAW_INT: 1.0,  # sent only with a GPS
    VFR_HUD: 4.0,  # not read by the controller
}
# ArduPilot's REQUEST_DATA_STREAM groups (MAV_DATA_STREAM id: messages), as its SRn_ rates.
AP_STREAMS = {
    2: (SYS_STATUS, EXTENDED_SYS_STATE, GPS_RAW_INT),  # EXTENDED_STATUS
    3: (RC_CHANNELS,),  # RC_CHANNELS
    6: (LOCAL_POSITION_NED, GLOBAL_POSITION_INT),  # POSITION
    10: (ATTITUDE, AHRS2),  # EXTRA1
    12: (EKF_STATUS_REPORT, SYSTEM_TIME, BATTERY_STATUS),  # EXTRA3
}
# EKF_STATUS_FLAGS / ESTIMATOR_STATUS_FLAGS bits (the same low bits in both firmwares).
EKF_ATTITUDE, EKF_VEL_HORIZ, EKF_VEL_VERT, EKF_POS_HORIZ_REL = 1, 2, 4, 8
EKF_POS_HORIZ_ABS, EKF_POS_VERT_ABS, EKF_CONST_POS_MODE = 16, 32, 128
EKF_PRED_POS_HORIZ_REL, EKF_PRED_POS_HORIZ_ABS, EKF_UNINITIALIZED = 256, 512, 1024
SENSOR_VISION_POSITION, SENSOR_GPS, SENSOR_RC_RECEIVER = 128, 32, 65536
ESTIMATOR_FAULTS = ("none", "attitude", "velocity", "compass", "position", "uninitialised")
"""What ``estimator_fault`` can break: the attitude flag (bad), velocity rejected (bad), a
compass test ratio of 0.6 (degraded), horizontal position lost (constant-position mode: bad
only for a controller that flies on the vehicle's own pose), an EKF not started (bad)."""
PREARM_REPORT_S = 30.0  # ArduPilot repeats a failing pre-arm check's text this often
HEALTHY_RATIO = 0.1  # the test ratios (and ArduPilot's roots of them) of a settled EKF
IDLE_CURRENT_A = 0.4  # the flight controller and receiver alone
HOVER_CURRENT_A = 6.0  # a 3S quadrotor of the Hummingbird's size hovering
AP_STREAM_MAX_HZ = 50.0


@dataclasses.dataclass(frozen=True, kw_only=True)
class EmulatorConfig:
    """How the emulated vehicle behaves.

    Attributes:
        listen: Where to listen, as pymavlink takes it (``udpin:127.0.0.1:14550``).
        autopilot: ``px4`` or ``ardupilot``.
        system_id: The vehicle's MAVLink system id.
        component_id: The autopilot's component id.
        rate_hz: Physics and pose-stream rate, Hz.
        hover_throttle: Normalised thrust that holds m·g (the vehicle's truth, which the
            controller's ``--hover-throttle`` should match).
        mirrored: Emulate an autopilot whose roll and pitch command frame is mirrored
            (docs/paper.md, erratum 2).
        noise_mm: Position noise σ of the pose stream, mm.
        noise_mrad: Angle noise σ of the pose stream, mrad.
        seed: Seed of the noise.
        wind: Constant world-frame force, N.
        odometry: Also stream ODOMETRY.
        start: Where the vehicle starts, x, y, z (ENU, m).
        message_interval: Honour MAV_CMD_SET_MESSAGE_INTERVAL (False: refuse it, as old
            firmware does, so only REQUEST_DATA_STREAM turns ArduPilot's streams on).
        spool_up_s: ArduPilot's spool-up after arming, s (0: none).
        ground_z: Height of the ground in the frame of the poses sent (ENU, m): the
            estimator's origin is this far below the ground (PX4 sets its origin while its
            height still settles, so on the ground it can read z = 0.55 m).
        pose_max_hz: The pose messages (ATTITUDE, LOCAL_POSITION_NED, ODOMETRY) stream at
            most this fast, whatever is asked (None: as asked).
        pose_jitter_ms: Each pose message leaves a random 0 to this many ms late (on the
            physics tick), its stamp unchanged: a machine that delays some messages.
        signing_key: The 32-byte MAVLink 2 signing key, or None: with one, only messages
            signed with it are taken, and everything sent is signed.
        battery_cells: Cells of its pack (SYS_STATUS voltage = cells x the cell voltage).
        battery_start_v: The cell voltage at start, V (4.2: full).
        battery_drain_v_per_min: How fast a cell drains while armed, V/min (0: never).
        estimator_fault_s: The fault clears (the EKF recovers) this long after a ground
            station is first heard, s; 0: it stays.
        estimator_fault: Break the estimator's report (:data:`ESTIMATOR_FAULTS`), as a
            real EKF that lost its attitude or rejects its velocity would send it.
            Unbroken, the emulated EKF fuses external vision (the poses it streams are
            that good), as a lab's autopilot fed mocap by a companion computer does.
        gps: A GPS is fitted (3D fix, 12 satellites): GPS_RAW_INT, and the EKF also has
            an absolute position.
        rc: An RC receiver is fitted: RC_CHANNELS (rssi 80 %: PX4 sends 80, ArduPilot 203
            of 254) and SYS_STATUS's RC bit.
        model: Fly this vehicle model (``gcs identify``'s format: eq 13 per attitude axis
            with its delay, eq 12 per translational axis, z as eq 11) instead of the
            paper's autopilot model: a vehicle whose coefficients identification must find.
    """

    listen: str
    autopilot: _mav.AutopilotKind = "px4"
    system_id: int = 1
    component_id: int = 1
    rate_hz: float = 120.0
    hover_throttle: float = 0.5
    mirrored: bool = False
    noise_mm: float = 0.0
    noise_mrad: float = 0.0
    seed: int = 0
    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    odometry: bool = True
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    message_interval: bool = True
    spool_up_s: float = SPOOL_UP_S
    ground_z: float = 0.0
    pose_max_hz: float | None = None
    pose_jitter_ms: float = 0.0
    signing_key: bytes | None = dataclasses.field(default=None, repr=False)
    battery_cells: int = 3
    battery_start_v: float = 4.2
    battery_drain_v_per_min: float = 0.0
    estimator_fault: str = "none"
    estimator_fault_s: float = 0.0
    gps: bool = False
    rc: bool = False
    model: VehicleModel | None = None

    def __post_init__(self) -> None:
        if self.estimator_fault not in ESTIMATOR_FAULTS:
            raise ValueError(
                f"emulator estimator_fault must be one of {', '.join(ESTIMATOR_FAULTS)}, "
                f"got {self.estimator_fault!r}"
            )
        if not (math.isfinite(self.estimator_fault_s) and 0.0 <= self.estimator_fault_s <= 3600):
            raise ValueError(
                f"emulator estimator_fault_s must be in [0, 3600] s, got {self.estimator_fault_s!r}"
            )


BATTERY_EMPTY_V = 3.0  # a cell's voltage never drains below this
BATTERY_REMAINING = (3.3, 4.2)  # cell voltage at 0 % and at 100 % remaining


class VehicleEmulator:
    """One emulated vehicle on one MAVLink endpoint.

    Args:
        config: How it behaves.
    """

    def __init__(self, config: EmulatorConfig) -> None:
        from gcs.sim.plant import SimPlant

        self.config = config
        self.profile = _mav.profile(config.autopilot)
        self.px4 = config.autopilot == "px4"
        mavutil = _mav.mavutil()
        self.mavlink = mavutil.mavlink
        self.conn = mavutil.mavlink_connection(
            config.listen,
            source_system=config.system_id,
            source_component=config.component_id,
            dialect=_mav.DIALECT,
        )
        self.mav = self.conn.mav
        self.mav.robust_parsing = True
        if config.signing_key is not None:
            self.conn.setup_signing(
                config.signing_key, sign_outgoing=True, allow_unsigned_callback=lambda m, i: False
            )
        # Message id -> interval, s (0: off). What streams before anyone asks.
        self.intervals: dict[int, float] = (
            {m: 1.0 / hz for m, hz in PX4_DEFAULT_HZ.items()} if self.px4 else {}
        )
        if not config.odometry:
            self.intervals.pop(ODOMETRY, None)
        self._next_send: dict[int, float] = {}
        self._held: list[tuple[float, int, Any]] = []  # (due, msg id, message) held back
        self.gcs_system: int | None = None  # the first ground station heard
        self.forwarded = 0
        self.bad_signature = 0
        self.armed_at: float | None = None
        self.land_complete = True
        self.took_off = False
        self._low_since: float | None = None
        if config.model is None:
            self.plant = SimPlant("autopilot", yaw_input="rate", wind=config.wind)
        else:
            self.plant = SimPlant(
                "identified", yaw_input="rate", wind=config.wind, vehicle_model=config.model
            )
        self.plant.step(np.zeros(CMD_SIZE), 1.0 / config.rate_hz)  # load the kernel now
        state = np.zeros(STATE_SIZE)
        state[X], state[Y], state[Z] = config.start
        self.plant.reset(state)
        self.weight = self.plant.vehicle.hover_thrust
        self.mass = self.plant.vehicle.mass
        self.thrust = ThrustMap(weight=self.weight, hover_throttle=config.hover_throttle)
        self.dt = 1.0 / config.rate_hz
        self.cmd = np.zeros(CMD_SIZE)
        self.rng = np.random.default_rng(config.seed)
        self.armed = False
        self._armed_s = 0.0  # time armed, s (the battery drains over it)
        self._battery_t: float | None = None
        self.mode = PX4_POSCTL if self.px4 else AP_STABILIZE
        self.params: dict[str, tuple[float, int]] = (
            {
                "COM_RCL_EXCEPT": (0.0, _mav.MAV_PARAM_TYPE_INT32),
                "COM_OF_LOSS_T": (1.0, _mav.MAV_PARAM_TYPE_REAL32),
                "COM_OBL_RC_ACT": (0.0, _mav.MAV_PARAM_TYPE_INT32),
            }
            if self.px4
            else {
                "GUID_OPTIONS": (0.0, _mav.MAV_PARAM_TYPE_INT32),
                "GUID_TIMEOUT": (3.0, _mav.MAV_PARAM_TYPE_REAL32),
            }
        )
        self.setpoint: tuple[float, float, float, float] | None = None  # roll, pitch, yaw, thr
        self.last_setpoint: float | None = None
        self.stream_since: float | None = None
        self.setpoints = 0
        self.failsafe = False
        self.pose_on = True
        self.mocap_rx = 0
        self.estimator_fault = config.estimator_fault  # a test may change it while running
        self.bad_rx = 0
        self.foreign_rx = 0
        self.landed_since: float | None = None
        self.t0 = time.monotonic()
        self._t_phys = 0.0
        self._next_heartbeat = 0.0
        self._next_report = 1.0
        self._next_prearm = math.inf  # 2 s after a ground station is first heard
        self._fault_clears = math.inf
        self._stop = threading.Event()

    # ---- clock ----------------------------------------------------------------------
    def now(self) -> float:
        """Seconds since boot."""
        return time.monotonic() - self.t0

    def _boot_ms(self) -> int:
        return int(self.now() * 1000.0) & 0xFFFFFFFF

    # ---- receiving -------------------------------------------------------------------
    def drain(self, limit: int = 500) -> None:
        """Handles every message waiting (at most ``limit``)."""
        for _ in range(limit):
            try:
                msg = self.conn.recv_msg()
            except Exception:  # a frame pymavlink cannot take apart: count it, go on
                self.bad_rx += 1
                continue
            if msg is None:
                return
            try:
                self._handle(msg)
            except Exception:
                _log.exception("emulator: handling %s failed", msg.get_type())
                self.bad_rx += 1

    def _handle(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            rejected = self.mav.signing.reject_count if self.config.signing_key else 0
            if rejected != self.bad_signature:
                self.bad_signature = rejected
            else:
                self.bad_rx += 1
            return
        if kind == "HEARTBEAT":
            if self.gcs_system is None:
                self.gcs_system = msg.get_srcSystem()
                self._next_prearm = self.now() + 2.0
                if self.config.estimator_fault_s > 0:
                    self._fault_clears = self.now() + self.config.estimator_fault_s
            elif not self.px4 and msg.get_srcSystem() not in (
                self.gcs_system,
                self.config.system_id,
            ):
                # ArduPilot routes MAVLink between its links: another ground station's
                # heartbeat reaches ours.
                self.conn.write(msg.get_msgbuf())
                self.forwarded += 1
            return
        target = getattr(msg, "target_system", None)
        if target is not None and target not in (0, self.config.system_id):
            self.foreign_rx += 1
            return
        now = self.now()
        if kind == "SET_ATTITUDE_TARGET":
            # The old setpoint flew until this one arrived; the new one flies from now
            # (a real autopilot's inner loop takes it at once, not at our pose tick).
            self._advance(now)
            self._on_attitude_target(msg, now)
        elif kind == "COMMAND_LONG":
            self._on_command(msg, now)
        elif kind == "SET_MODE":
            ok = self._set_mode(int(msg.custom_mode), now)
            if not ok:
                self._text(4, f"mode {msg.custom_mode} refused")
        elif kind == "PARAM_REQUEST_READ":
            self._send_param(str(msg.param_id))
        elif kind == "PARAM_SET":
            self._on_param_set(msg)
        elif kind == "REQUEST_DATA_STREAM":
            self._on_data_stream(msg)
        elif kind == "PARAM_REQUEST_LIST":
            for name in self.params:
                self._send_param(name)
        elif kind in ("ATT_POS_MOCAP", "VISION_POSITION_ESTIMATE"):
            self.mocap_rx += 1

    def _on_attitude_target(self, msg: Any, now: float) -> None:
        mask = int(msg.type_mask)
        if self.px4:
            if mask & 128:  # attitude ignored: a body-rate setpoint, which we do not fly
                self._text(4, "emulator: body-rate setpoints are not emulated")
                return
        elif mask not in (0, 7):
            # ArduPilot rejects a quaternion mixed with some rates, and resets GUIDED.
            self.setpoint = None
            self._text(4, f"Guided: type mask {mask} rejected")
            return
        q = [float(v) for v in msg.q]
        thrust = float(msg.thrust)
        if not all(math.isfinite(v) for v in (*q, thrust)):
            return
        roll, pitch, yaw = quat_to_euler(*q)
        if self.stream_since is None or (
            self.last_setpoint is not None and now - self.last_setpoint > STREAM_GAP_S
        ):
            self.stream_since = now
        self.last_setpoint = now
        self.setpoints += 1
        self.setpoint = (roll, pitch, yaw, min(max(thrust, 0.0), 1.0))
        if self.failsafe and not self.px4:
            self.failsafe = False  # ArduPilot resumes guided flight when setpoints return
            self._text(6, "Guided: setpoints resumed")

    def _on_data_stream(self, msg: Any) -> None:
        if self.px4:
            return  # PX4 ignores REQUEST_DATA_STREAM
        groups = AP_STREAMS if msg.req_stream_id == 0 else {}
        if msg.req_stream_id in AP_STREAMS:
            groups = {msg.req_stream_id: AP_STREAMS[msg.req_stream_id]}
        hz = min(float(msg.req_message_rate), AP_STREAM_MAX_HZ)
        for ids in groups.values():
            for m in ids:
                if msg.start_stop and hz > 0:
                    self.intervals[m] = 1.0 / hz
                else:
                    self.intervals.pop(m, None)

    def _on_interval(self, msg: Any) -> int:
        if not self.config.message_interval:
            return _mav.MAV_RESULT_UNSUPPORTED
        m, interval_us = int(msg.param1), float(msg.param2)
        # Both firmwares take an interval for a stream they have no data for (GPS_RAW_INT
        # without a GPS): accepted, and it stays quiet.
        known = {*PX4_DEFAULT_HZ, *(i for ids in AP_STREAMS.values() for i in ids), ODOMETRY}
        if m not in known or (m == ODOMETRY and not self.config.odometry):
            return _mav.MAV_RESULT_DENIED
        if interval_us < 0:
            self.intervals.pop(m, None)
        elif interval_us == 0:  # the default rate
            default = PX4_DEFAULT_HZ.get(m) if self.px4 else None
            if default:
                self.intervals[m] = 1.0 / default
            else:
                self.intervals.pop(m, None)
        else:
            self.intervals[m] = interval_us / 1e6
        return _mav.MAV_RESULT_ACCEPTED

    def _on_command(self, msg: Any, now: float) -> None:
        cmd = int(msg.command)
        result = _mav.MAV_RESULT_UNSUPPORTED
        if cmd == _mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._on_interval(msg)
        elif cmd == _mav.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 >= 0.5:
                result = self._arm(now)
            else:
                result = self._disarm(force=abs(msg.param2 - 21196.0) < 0.5)
        elif cmd == _mav.MAV_CMD_DO_SET_MODE:
            if self.px4:
                custom = _mav.px4_custom_mode(int(msg.param2), int(msg.param3))
            else:
                custom = int(msg.param2)
            result = (
                _mav.MAV_RESULT_ACCEPTED
                if self._set_mode(custom, now)
                else (_mav.MAV_RESULT_DENIED)
            )
        self.mav.command_ack_send(cmd, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())

    def _streaming(self, now: float) -> bool:
        return (
            self.stream_since is not None
            and self.last_setpoint is not None
            and now - self.last_setpoint <= STREAM_GAP_S
            and self.last_setpoint - self.stream_since >= 1.0
        )

    def _set_mode(self, custom: int, now: float) -> bool:
        if custom == self.mode:
            return True
        if self.px4 and custom == self.profile.attitude_mode and not self._streaming(now):
            self._text(4, "Switching to Offboard is currently not available")
            return False
        if custom not in (
            self.profile.attitude_mode,
            PX4_POSCTL,
            PX4_AUTO_LAND,
            PX4_AUTO_LOITER,
            AP_STABILIZE,
            AP_LAND,
        ):
            return False
        self.mode = custom
        self.failsafe = False
        self._text(6, f"mode {self._mode_name()}")
        return True

    def _mode_name(self) -> str:
        names = {
            self.profile.attitude_mode: self.profile.attitude_mode_name,
            PX4_POSCTL if self.px4 else AP_STABILIZE: "POSCTL" if self.px4 else "STABILIZE",
            PX4_AUTO_LAND if self.px4 else AP_LAND: "AUTO.LAND" if self.px4 else "LAND",
            PX4_AUTO_LOITER: "AUTO.LOITER",
        }
        return names.get(self.mode, str(self.mode))

    def _arm(self, now: float) -> int:
        if self.armed:
            return _mav.MAV_RESULT_ACCEPTED
        if self.px4 and self.mode == self.profile.attitude_mode and not self._streaming(now):
            self._text(4, "Arming denied: offboard setpoints not streaming")
            return _mav.MAV_RESULT_DENIED
        if self.estimator_fault in ("attitude", "velocity", "uninitialised"):
            self._prearm_report()  # both firmwares refuse to arm on a failing EKF
            return _mav.MAV_RESULT_DENIED
        self.armed = True
        self.armed_at = now
        self.land_complete = True
        self.took_off = False
        self._low_since = None
        self.landed_since = None
        self._text(6, "Armed")
        return _mav.MAV_RESULT_ACCEPTED

    def _disarm(self, *, force: bool) -> int:
        if not self.armed:
            return _mav.MAV_RESULT_ACCEPTED
        if not force and not self.land_complete:
            # ArduPilot: a MAVLink disarm only once its landing detector says landed;
            # PX4 likewise refuses one in the air. Forced (21196) always works.
            self._text(4, "Disarming denied: not landed")
            return _mav.MAV_RESULT_DENIED
        self.armed = False
        self._text(6, "Disarmed")
        return _mav.MAV_RESULT_ACCEPTED

    def _on_param_set(self, msg: Any) -> None:
        name = str(msg.param_id)
        if name not in self.params:
            return  # as the firmwares do: an unknown parameter gets no PARAM_VALUE
        _, ptype = self.params[name]
        value = _mav.decode_param(
            float(msg.param_value), ptype, bytewise=self.profile.bytewise_params
        )
        if math.isfinite(value):
            self.params[name] = (value, ptype)
        self._send_param(name)

    def _send_param(self, name: str) -> None:
        if name not in self.params:
            return
        value, ptype = self.params[name]
        names = list(self.params)
        raw = _mav.encode_param(value, ptype, bytewise=self.profile.bytewise_params)
        self.mav.param_value_send(name.encode(), raw, ptype, len(names), names.index(name))

    def _text(self, severity: int, text: str) -> None:
        self.mav.statustext_send(severity, text[:50].encode())

    # ---- flying ----------------------------------------------------------------------
    def _param(self, name: str) -> float:
        return self.params[name][0]

    def _thrust_for_climb(self, vz_d: float) -> float:
        s = self.plant.state
        tilt = max(math.cos(s[PHI]) * math.cos(s[THETA]), 0.5)
        return float(self.mass * (self.plant.vehicle.gravity + CLIMB_KP * (vz_d - s[VZ])) / tilt)

    def _command(self, now: float) -> None:
        """The model's command (φd, θd, yaw rate, u1) from the mode and the setpoint."""
        s = self.plant.state
        cmd = self.cmd
        cmd[:] = 0.0
        if not self.armed:
            return
        timeout = self._param("COM_OF_LOSS_T" if self.px4 else "GUID_TIMEOUT")
        in_attitude_mode = self.mode == self.profile.attitude_mode
        stale = self.last_setpoint is None or now - self.last_setpoint > timeout
        if in_attitude_mode and stale and not self.failsafe:
            self.failsafe = True
            if self.px4 and int(self._param("COM_OBL_RC_ACT")) == int(_mav.PX4_OBL_HOLD):
                self.mode = PX4_AUTO_LOITER
                self._text(2, "Failsafe: offboard lost, holding")
            elif self.px4:  # Land, or a fallback that ends in a landing here
                self.mode = PX4_AUTO_LAND
                self._text(2, "Failsafe: offboard lost, landing")
            else:
                self._text(2, "Guided: setpoints timed out, level, holding altitude")
        self._detect_landing(now)
        if not self.armed:
            return
        spooling = (
            not self.px4
            and self.armed_at is not None
            and now - self.armed_at < self.config.spool_up_s
        )
        if in_attitude_mode and not self.failsafe and self.setpoint is not None:
            roll, pitch, yaw, throttle = self.setpoint
            if spooling:
                return  # motors still spooling to spin-min: nothing lifts yet
            phi_d, theta_d, psi_d = euler_ned_to_enu(roll, pitch, yaw)
            sign = -1.0 if self.config.mirrored else 1.0
            cmd[0] = sign * phi_d
            cmd[1] = sign * theta_d
            cmd[2] = YAW_KP * wrap_angle(psi_d - s[PSI])
            if self.px4 or int(self._param("GUID_OPTIONS")) & 8:
                cmd[3] = self.thrust.to_newtons(throttle)
            else:  # ArduPilot without GUID_OPTIONS bit 3: thrust is a climb-rate demand
                cmd[3] = self._thrust_for_climb((throttle - 0.5) * 2.0 * PILOT_SPEED_UP)
            return
        # Level, and either land (PX4 land, ArduPilot LAND) or hold altitude.
        landing = self.mode in ((PX4_AUTO_LAND,) if self.px4 else (AP_LAND,))
        cmd[3] = self._thrust_for_climb(-PX4_LAND_SPEED if landing else 0.0)
        if landing and s[Z] < 0.02:
            if self.landed_since is None:
                self.landed_since = now
            elif now - self.landed_since > 1.0:
                self.armed = False
                self._text(6, "Landed, disarmed")
        else:
            self.landed_since = None

    def _detect_landing(self, now: float) -> None:
        """The firmware's landing detector: low throttle, on the ground and still, for a
        while. ArduPilot then allows a MAVLink disarm; PX4 disarms by itself."""
        s = self.plant.state
        throttle = self.setpoint[3] if self.setpoint is not None else 0.0
        low = s[Z] < 0.05 and abs(s[VZ]) < 0.2 and throttle < 0.5 * self.config.hover_throttle
        if s[Z] > 0.1:
            self.land_complete = False
            self.took_off = True
        if not low:
            self._low_since = None
            return
        if self._low_since is None:
            self._low_since = now
        held = now - self._low_since
        if not self.land_complete and held >= AP_LAND_DETECT_S:
            self.land_complete = True
        if self.px4 and self.armed and self.took_off and held >= PX4_DISARM_LAND_S:
            self.armed = False  # only after a flight, as PX4's COM_DISARM_LAND
            self._text(6, "Disarmed by landing")

    def _advance(self, now: float) -> None:
        """Integrates the model from the last advance to ``now`` under the current mode."""
        dt = now - self._t_phys
        if dt <= 1e-6:
            return
        self._command(now)
        self.plant.step(self.cmd, min(dt, 0.05))  # a stall is not a physics step of seconds
        self._t_phys = now

    def step(self) -> None:
        """Brings the physics up to now, then sends the pose stream (and the slow traffic)."""
        now = self.now()
        self._advance(now)
        if now >= self._fault_clears:
            self._fault_clears = math.inf
            self.estimator_fault = "none"
        self._send_streams(now)
        if now >= self._next_heartbeat:
            # Exactly 1 Hz, as both firmwares: the next one a second after the last due.
            self._next_heartbeat = max(self._next_heartbeat + 1.0, now - 0.5)
            self._heartbeat()
        if now >= self._next_report:
            self._next_report = now + 1.0
            boot = self._boot_ms()
            self.mav.named_value_int_send(boot, b"mocap_rx", self.mocap_rx)
            self.mav.named_value_int_send(boot, b"bad_rx", self.bad_rx)
        if now >= self._next_prearm:
            self._next_prearm = now + PREARM_REPORT_S
            self._prearm_report()

    def _prearm_report(self) -> None:
        """What a firmware repeats while disarmed with a failing pre-arm check: ArduPilot's
        "PreArm: ..." (CRITICAL), PX4's "Preflight Fail: ..." (the wording approximated)."""
        fault = self.estimator_fault
        if self.armed or fault in ("none", "compass", "position"):
            return
        what = {
            "attitude": "attitude is bad",
            "velocity": "velocity variance",
            "uninitialised": "not started",
        }[fault]
        if self.px4:
            self._text(2, f"Preflight Fail: ekf2 {what}")
        else:
            self._text(2, f"PreArm: EKF {what}")

    def _landed_state(self) -> int:
        """MAV_LANDED_STATE: 1 on the ground (the landing detector's word), 2 in the air."""
        return 1 if not self.armed or self.land_complete else 2

    def _heartbeat(self) -> None:
        base = _mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base |= _mav.MAV_MODE_FLAG_SAFETY_ARMED
        status = _mav.MAV_STATE_ACTIVE if self.armed else _mav.MAV_STATE_STANDBY
        if self.failsafe:
            status = _mav.MAV_STATE_CRITICAL
        self.mav.heartbeat_send(
            _mav.MAV_TYPE_QUADROTOR, self.profile.autopilot_id, base, self.mode, status
        )

    def _due(self, now: float) -> set[int]:
        due = set()
        cap = self.config.pose_max_hz
        for m, interval in self.intervals.items():
            if cap is not None and m in POSE_IDS:
                interval = max(interval, 1.0 / cap)
            if interval <= self.dt * 1.01:  # as fast as the physics: every step
                due.add(m)
                continue
            nxt = self._next_send.get(m, 0.0)
            if now >= nxt - 0.5 * self.dt:  # a tick early rather than a tick late
                due.add(m)
                # On schedule; after a gap (or at the first), from now: never a burst.
                self._next_send[m] = max(nxt + interval, now + interval - self.dt)
        return due

    def _send_streams(self, now: float) -> None:
        self._release_held(now)
        due = self._due(now)
        if not due:
            return
        if self.pose_on:
            self._send_pose(due)
        boot = self._boot_ms()
        s = self.plant.state
        vision = self.estimator_fault not in ("position", "uninitialised")
        if SYS_STATUS in due:
            sensors = 0x1 | 0x2 | 0x8  # gyro, accelerometer, absolute pressure
            if self.config.gps:
                sensors |= SENSOR_GPS
            if self.config.rc:
                sensors |= SENSOR_RC_RECEIVER
            if vision:  # both firmwares flag the vision sensor while they fuse it
                sensors |= SENSOR_VISION_POSITION
            cell = self.cell_v(now)
            self.mav.sys_status_send(
                sensors,
                sensors,
                sensors,
                200,
                round(1000 * cell * self.config.battery_cells),
                round(100 * self.current_a()),
                self.remaining_pct(cell),
                0,
                0,
                0,
                0,
                0,
                0,
            )
        if BATTERY_STATUS in due:
            # As PX4's stream and ArduPilot's without per-cell sensing send it: the pack's
            # voltage in the first cell's field, the others unused (UINT16_MAX).
            cell = self.cell_v(now)
            pack_mv = round(1000 * cell * self.config.battery_cells)
            self.mav.battery_status_send(
                0,
                0,  # MAV_BATTERY_FUNCTION_UNKNOWN (PX4: ALL, also 0)
                1,  # MAV_BATTERY_TYPE_LIPO
                32767,  # temperature unknown (INT16_MAX)
                [pack_mv] + [65535] * 9,
                round(100 * self.current_a()),
                -1,
                -1,
                self.remaining_pct(cell),
            )
        if EXTENDED_SYS_STATE in due:
            self.mav.extended_sys_state_send(0, self._landed_state())
        if EKF_STATUS_REPORT in due or ESTIMATOR_STATUS in due:
            flags, ratios = self._estimator(vision=vision)
            if EKF_STATUS_REPORT in due:
                self.mav.ekf_status_report_send(flags, *ratios, 0.0)
            if ESTIMATOR_STATUS in due:
                px4_flags = flags & ~EKF_UNINITIALIZED  # PX4: 1024 is GPS_GLITCH
                self.mav.estimator_status_send(
                    int(now * 1e6), px4_flags, *ratios, 0.0, 0.0, 0.02, 0.02
                )
        if RC_CHANNELS in due and self.config.rc:
            rssi = 80 if self.px4 else 203  # PX4: its receiver's %; ArduPilot: 0-254
            self.mav.rc_channels_send(boot, 8, *([1500] * 8), *([65535] * 10), rssi)
        if GPS_RAW_INT in due and self.config.gps:
            self.mav.gps_raw_int_send(int(now * 1e6), 3, 0, 0, 0, 80, 120, 0, 0, 12)
        if GLOBAL_POSITION_INT in due:
            alt = int(s[Z] * 1000)
            self.mav.global_position_int_send(boot, 0, 0, alt, alt, 0, 0, 0, 0)
        if AHRS2 in due:
            self.mav.ahrs2_send(float(s[PHI]), float(-s[THETA]), 0.0, 0.0, 0, 0)
        if SYSTEM_TIME in due:
            self.mav.system_time_send(time.time_ns() // 1000, boot)
        if VFR_HUD in due:
            self.mav.vfr_hud_send(0.0, 0.0, 0, 0, float(s[Z]), float(s[VZ]))

    def _estimator(self, *, vision: bool) -> tuple[int, tuple[float, float, float, float]]:
        """The EKF's flags and its velocity, horizontal, vertical and compass test ratios
        (ArduPilot sends their roots, PX4 the ratios: both 1.0 at rejection)."""
        flags = EKF_ATTITUDE | EKF_VEL_VERT | EKF_POS_VERT_ABS
        if vision or self.config.gps:
            flags |= EKF_VEL_HORIZ | EKF_POS_HORIZ_REL | EKF_PRED_POS_HORIZ_REL
        if self.config.gps:
            flags |= EKF_POS_HORIZ_ABS | EKF_PRED_POS_HORIZ_ABS
        if not (vision or self.config.gps):
            flags |= EKF_CONST_POS_MODE  # no horizontal aiding: it holds its last position
        r = HEALTHY_RATIO
        vel, horiz, vert, compass = r, r, r, r
        fault = self.estimator_fault
        if fault == "attitude":
            flags &= ~EKF_ATTITUDE
        elif fault == "velocity":
            vel = 1.3
        elif fault == "compass":
            compass = 0.6
        elif fault == "uninitialised":
            flags = EKF_UNINITIALIZED if not self.px4 else 0
            vel = horiz = vert = compass = 0.0
        return flags, (vel, horiz, vert, compass)

    def current_a(self) -> float:
        """The pack's current now, A: the electronics, plus the motors' share of a hover
        current in proportion to the thrust commanded."""
        if not self.armed:
            return IDLE_CURRENT_A
        return IDLE_CURRENT_A + HOVER_CURRENT_A * max(0.0, float(self.cmd[3])) / self.weight

    @staticmethod
    def remaining_pct(cell: float) -> int:
        """Charge left from the cell voltage, % (linear between 3.3 and 4.2 V)."""
        lo, hi = BATTERY_REMAINING
        return round(100 * min(1.0, max(0.0, (cell - lo) / (hi - lo))))

    def cell_v(self, now: float) -> float:
        """The pack's cell voltage now, V: it drains while armed."""
        last = self._battery_t
        self._battery_t = now
        if self.armed and last is not None:
            self._armed_s += now - last
        drained = self.config.battery_drain_v_per_min * self._armed_s / 60.0
        return max(BATTERY_EMPTY_V, self.config.battery_start_v - drained)

    def _release_held(self, now: float) -> None:
        if not self._held:
            return
        while self._held and now >= self._held[0][0]:
            _, _, msg = self._held.pop(0)
            self.mav.send(msg)

    def _out(self, m: int, msg: Any) -> None:
        """Sends a pose message now, or holds it back a random while (``pose_jitter_ms``)."""
        jitter = self.config.pose_jitter_ms
        if jitter > 0.0:
            # In order, as a delayed process sends: never before one held back earlier.
            due = self.now() + float(self.rng.uniform(0.0, jitter)) * 1e-3
            if self._held:
                due = max(due, self._held[-1][0])
            if due - self.now() >= 0.5 * self.dt:
                self._held.append((due, m, msg))
                return
        self.mav.send(msg)

    def _send_pose(self, due: set[int]) -> None:
        s = self.plant.state.copy()
        s[Z] += self.config.ground_z  # the estimator's frame, not the ground's
        if self.config.noise_mm > 0.0:
            s[0:3] += self.rng.normal(0.0, self.config.noise_mm * 1e-3, 3)
        if self.config.noise_mrad > 0.0:
            s[6:9] += self.rng.normal(0.0, self.config.noise_mrad * 1e-3, 3)
        boot = self._boot_ms()
        roll, pitch, yaw = euler_enu_to_ned(s[6], s[7], s[8])
        p, q, r = body_rates_flu(s[6], s[7], s[9], s[10], s[11])
        n, e, d = enu_to_ned(s[X], s[Y], s[Z])
        vn, ve, vd = enu_to_ned(s[VX], s[VY], s[VZ])
        if ATTITUDE in due:
            self._out(ATTITUDE, self.mav.attitude_encode(boot, roll, pitch, yaw, p, -q, -r))
        if LOCAL_POSITION_NED in due:
            self._out(
                LOCAL_POSITION_NED,
                self.mav.local_position_ned_encode(boot, n, e, d, vn, ve, vd),
            )
        if ODOMETRY in due and self.config.odometry:
            quat = euler_to_quat(roll, pitch, yaw)
            nan21 = [math.nan] * 21
            odometry = self.mav.odometry_encode(
                int(self.now() * 1e6),
                _mav.MAV_FRAME_LOCAL_NED,
                _mav.MAV_FRAME_BODY_FRD,
                n,
                e,
                d,
                quat,
                vn,
                ve,
                vd,
                p,
                -q,
                -r,
                nan21,
                nan21,
            )
            self._out(ODOMETRY, odometry)

    # ---- running ---------------------------------------------------------------------
    def stop(self) -> None:
        """Asks :meth:`run` to return (thread-safe)."""
        self._stop.set()

    def run(self, *, duration: float | None = None) -> None:
        """Runs at the configured rate until :meth:`stop` or ``duration`` seconds."""
        start = time.monotonic()
        deadline = start
        fd = self.conn.port.fileno() if hasattr(self.conn, "port") else None
        while not self._stop.is_set():
            if duration is not None and time.monotonic() - start >= duration:
                return
            self.drain()
            self.step()
            deadline += self.dt
            late = time.monotonic() - deadline
            if late > 0.5:  # far behind (a stopped process): resynchronise, don't burst
                deadline = time.monotonic()
            # Sleep till the next tick, waking early to handle what arrives (acks and
            # parameters answer promptly; setpoints wait for the tick).
            for _ in range(100):
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                if fd is None:
                    time.sleep(left)
                    break
                ready, _, _ = select.select([fd], [], [], left)
                if ready:
                    self.drain()

    def close(self) -> None:
        """Closes the link."""
        try:
            self.conn.close()
        except Exception:
            _log.debug("close failed", exc_info=True)

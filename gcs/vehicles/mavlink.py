"""The MAVLink vehicle: a real (or emulated) autopilot behind one link.

Threads. A receiver thread parses what arrives (pymavlink, ~10 µs a message) and keeps
the newest heartbeat, parameters, acks and the vehicle's own pose, handed to the loop
through a lock and a bounded event deque, so a vehicle that floods, stalls or talks garbage
can never hold up a tick; it never sends. It also stays off the GIL from just before each
tick until that tick's setpoint is out (:meth:`MavlinkLink._wait_out_tick`): parsing in
the tick itself, tried first, put ~0.3 ms of parsing between tick start and wire. The loop
thread does all the sending: one SET_ATTITUDE_TARGET per tick, as soon as the command
exists, then HEARTBEAT at 1 Hz, parameter checks and the arming sequence.

What goes on the wire is what the paper's autopilot takes: desired roll and pitch, a yaw
setpoint (the controller's yaw-rate command integrated) and thrust, as a quaternion with
all three body rates ignored (type mask 7) and a normalised thrust (:class:`ThrustMap`).
Frames are converted here only (:mod:`gcs.core.frames`, :mod:`gcs.vehicles._frames`).
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import logging
import math
import select
import socket
import threading
import time
from typing import Any, Literal

from gcs.core._validate import check_range
from gcs.core.frames import (
    enu_to_ned,
    euler_enu_to_ned,
    euler_ned_to_enu,
    euler_to_quat,
    ned_to_enu,
    quat_to_euler,
    wrap_angle,
)
from gcs.mocap.gating import PoseSlot
from gcs.vehicles import _mav
from gcs.vehicles._frames import AttitudeSigns, ThrustMap, attitude_target

__all__ = ["LinkEvent", "MavlinkConfig", "MavlinkLink", "VehicleState"]

_log = logging.getLogger(__name__)
ForwardMocap = Literal["none", "att_pos_mocap", "vision"]

# Messages the link reads; any other type from the vehicle is counted as unexpected.
EXPECTED = frozenset(
    {
        "HEARTBEAT",
        "ATTITUDE",
        "LOCAL_POSITION_NED",
        "ODOMETRY",
        "COMMAND_ACK",
        "STATUSTEXT",
        "PARAM_VALUE",
        "NAMED_VALUE_INT",
        "SYS_STATUS",
        "EXTENDED_SYS_STATE",
        "ATTITUDE_TARGET",
        "TIMESYNC",
    }
)
ACK_TIMEOUT_S = 1.0
ACK_RETRIES = 3
PARAM_RETRY_S = 1.0
POLL_LIMIT = 64  # messages parsed per tick at most (the vehicle streams ~3 per tick)
POLL_BUDGET_S = 0.002  # and at most this long before checking the tick guard again
RECEIVE_BUFFER_BYTES = 1 << 20
TICK_GUARD_NS = 400_000  # the receiver keeps off the GIL this long before a tick


@dataclasses.dataclass(frozen=True, kw_only=True)
class MavlinkConfig:
    """One MAVLink vehicle.

    Attributes:
        url: The link as pymavlink takes it: ``udpout:HOST:PORT``, ``udpin:HOST:PORT``,
            ``tcp:HOST:PORT``, ``/dev/ttyUSB0,921600``.
        autopilot: ``px4`` or ``ardupilot``.
        system_id: Our own system id (a ground station: 255 by convention).
        component_id: Our component id (190: MAV_COMP_ID_MISSIONPLANNER).
        target_system: The vehicle's system id; messages from any other are counted.
        target_component: The autopilot's component id.
        heartbeat_timeout_s: Vehicle heartbeat silence that counts as a lost link, s.
        hover_throttle: Normalised thrust that holds m·g, (0, 1).
        thrust_exponent: Thrust curve exponent (:class:`ThrustMap`).
        attitude_sign: ``normal`` or ``mirrored`` roll/pitch command frame.
        forward_mocap: Send each mocap pose to the vehicle as ``att_pos_mocap``
            (PX4) or ``vision`` (VISION_POSITION_ESTIMATE, ArduPilot), or ``none``.
    """

    url: str
    autopilot: _mav.AutopilotKind = "px4"
    system_id: int = 255
    component_id: int = 190
    target_system: int = 1
    target_component: int = 1
    heartbeat_timeout_s: float = 1.0
    hover_throttle: float = 0.5
    thrust_exponent: float = 1.0
    attitude_sign: Literal["normal", "mirrored"] = "normal"
    forward_mocap: ForwardMocap = "none"

    def __post_init__(self) -> None:
        _mav.profile(self.autopilot)
        for name in ("system_id", "target_system"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 255:
                raise ValueError(
                    f"mavlink {name} must be a whole number in [1, 255], got {value!r}"
                )
        for name in ("component_id", "target_component"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 255:
                raise ValueError(
                    f"mavlink {name} must be a whole number in [0, 255], got {value!r}"
                )
        check_range(
            "mavlink", "heartbeat_timeout_s", self.heartbeat_timeout_s, lo=0.1, hi=60.0, unit="s"
        )
        AttitudeSigns.named(self.attitude_sign)
        if self.forward_mocap not in ("none", "att_pos_mocap", "vision"):
            raise ValueError(
                f"mavlink forward_mocap must be none, att_pos_mocap or vision, "
                f"got {self.forward_mocap!r}"
            )


@dataclasses.dataclass(frozen=True)
class LinkEvent:
    """Something the loop should publish as an event: kind ``fault`` or ``info``."""

    kind: Literal["fault", "info"]
    name: str
    detail: str
    data: dict[str, Any] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class _VehicleView:
    """What the receiver thread last heard (guarded by the link's lock)."""

    heartbeat_ns: int | None = None
    last_rx_ns: int | None = None
    armed: bool = False
    custom_mode: int = -1
    system_status: int = 0
    params: dict[str, tuple[float, int]] = dataclasses.field(default_factory=dict)
    acks: dict[int, int] = dataclasses.field(default_factory=dict)  # command -> result
    roll_pitch_yaw: tuple[float, float, float] | None = None
    named: dict[str, int] = dataclasses.field(default_factory=dict)
    odometry_seen: bool = False
    landed_state: int | None = None


@dataclasses.dataclass(frozen=True, kw_only=True)
class VehicleState:
    """What the vehicle itself last said about its state (one consistent snapshot).

    Attributes:
        heartbeat_age_s: Seconds since its last HEARTBEAT, or None before the first.
        armed: The HEARTBEAT's armed flag (MAV_MODE_FLAG_SAFETY_ARMED); None before the first.
        custom_mode: The HEARTBEAT's custom mode (ArduPilot: mode number, 20 is
            GUIDED_NOGPS; PX4: main mode in bits 16-23); None before the first.
        in_attitude_mode: Whether that is the mode that takes attitude targets.
        system_status: The HEARTBEAT's MAV_STATE (3 standby, 4 active, 5 critical).
        landed_state: EXTENDED_SYS_STATE's MAV_LANDED_STATE (1 on ground, 2 in air,
            3 taking off, 4 landing), or None when the vehicle has not sent one.
    """

    heartbeat_age_s: float | None
    armed: bool | None
    custom_mode: int | None
    in_attitude_mode: bool
    system_status: int
    landed_state: int | None


class MavlinkLink:
    """The link to one MAVLink vehicle, its arming sequence and its setpoint stream.

    Args:
        config: The vehicle and link.
        weight: m·g of the vehicle, N (thrust calibration).
        tilt_max: Largest roll or pitch sent, rad.
        pose_slot: Where the vehicle's own pose goes (for ``--mocap mavlink``), or None.
    """

    def __init__(
        self,
        config: MavlinkConfig,
        *,
        weight: float,
        tilt_max: float,
        pose_slot: PoseSlot | None = None,
    ) -> None:
        self.config = config
        self.profile = _mav.profile(config.autopilot)
        self.thrust_map = ThrustMap(
            weight=weight, hover_throttle=config.hover_throttle, exponent=config.thrust_exponent
        )
        self.signs = AttitudeSigns.named(config.attitude_sign)
        self.tilt_max = tilt_max
        self.pose_slot = pose_slot
        self.counts: collections.Counter[str] = collections.Counter()
        # Called on the receiver thread with (name, fields, stamp_ns) for each message
        # from the vehicle (a recorder); empty: nothing is converted.
        self.message_observers: list[Any] = []
        self.events: collections.deque[LinkEvent] = collections.deque(maxlen=1000)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._view = _VehicleView()
        mavutil = _mav.mavutil()
        self._mavlink = mavutil.mavlink
        try:
            self.conn = mavutil.mavlink_connection(
                config.url,
                source_system=config.system_id,
                source_component=config.component_id,
                dialect=_mav.DIALECT,
                autoreconnect=True,
            )
        except Exception as exc:
            raise ValueError(f"mavlink {config.url!r}: cannot open ({exc})") from None
        self.mav = self.conn.mav
        port = getattr(self.conn, "port", None)
        if isinstance(port, socket.socket) and port.type == socket.SOCK_DGRAM:
            # ~3 s of the vehicle's stream: a stalled process loses no ack or status text.
            with contextlib.suppress(OSError):
                port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
        self.opened_ns = time.monotonic_ns()
        self.yaw_sp = 0.0
        # False: send_tick sends no SET_ATTITUDE_TARGET at all (heartbeats, parameters and
        # commands still go), for a controller that must look at a vehicle before touching it.
        self.setpoints_enabled = True
        self._stream_since_ns: int | None = None
        self.sent = 0
        self.last_send_ns = 0
        self._next_heartbeat_ns = 0
        self._param_state: dict[str, str] = {p.name: "unknown" for p in self.profile.params}
        self._param_next_ns = 0
        self._sequence: list[tuple[str, int, tuple[float, ...]]] = []
        self._pending: tuple[str, int, tuple[float, ...], int, int] | None = None
        self._sequence_started_ns = 0
        self._refusal = ""
        self._seen_armed = False
        self.phase: Literal["idle", "arming", "armed", "disarming"] = "idle"
        self._was_lost = False
        self._was_airborne_armed = False
        self._announced: dict[str, int] = {}
        self._period_ns = 0
        self._thread = threading.Thread(target=self._receive, name="gcs-mavlink-rx", daemon=True)
        self._thread.start()

    # ---- receiving (receiver thread) ---------------------------------------------------
    def _receive(self) -> None:
        fd = getattr(self.conn, "fd", None)
        while not self._stop.is_set():
            try:
                if fd is not None:
                    select.select([fd], [], [], 0.05)
                else:
                    time.sleep(0.002)
            except (OSError, ValueError):  # closed under us
                if self._stop.is_set():
                    return
                time.sleep(0.05)
            self._wait_out_tick()
            self.poll()

    def _wait_out_tick(self) -> None:
        """Sleeps (GIL released) from TICK_GUARD_S before the next tick until its setpoint
        was sent (at most a period), so parsing never delays a tick's send."""
        period, last = self._period_ns, self.last_send_ns
        if period <= 0 or last <= 0:
            return
        now = time.monotonic_ns()
        if now < last + period - TICK_GUARD_NS or now > last + 2 * period:
            return  # not near a tick, or no tick is sending (setpoints off, loop stalled)
        sent = self.sent
        for _ in range(50):  # 50 x 0.2 ms: one period at 120 Hz, with margin
            if self.sent != sent or self._stop.is_set():
                return
            time.sleep(0.0002)

    def poll(self, *, limit: int = POLL_LIMIT, budget_s: float = POLL_BUDGET_S) -> int:
        """Parses what has arrived, without waiting; returns the messages handled.

        Bounded in count and time, so a flood (or a stream of garbage) costs a tick at most
        ``budget_s`` and the rest waits in the socket for the next tick.
        """
        deadline = time.perf_counter() + budget_s
        n = 0
        for n in range(1, limit + 1):
            try:
                msg = self.conn.recv_msg()
            except Exception:  # a frame the parser chokes on, or a closed socket
                self._count("bad_data")
                continue
            if msg is None:
                return n - 1
            try:
                self._on_message(msg)
            except Exception:
                _log.exception("mavlink: handling %s failed", msg.get_type())
                self._count("bad_data")
            if time.perf_counter() > deadline:
                break
            if n % 8 == 0:
                self._wait_out_tick()
        self._count("poll_budget_spent")
        return n

    def _count(self, what: str) -> None:
        with self._lock:
            self.counts[what] += 1

    def _on_message(self, msg: Any) -> None:
        kind = msg.get_type()
        now = time.monotonic_ns()
        if kind == "BAD_DATA":
            self._count("bad_data")
            return
        if msg.get_srcSystem() != self.config.target_system:
            self._count("foreign_system")
            return
        if kind not in EXPECTED:
            self._count("unexpected")
            return
        if self.message_observers:  # the flight log's /vehicle/NAME channels
            fields = msg.to_dict()
            stamp = time.time_ns()
            for observer in self.message_observers:
                observer(kind, fields, stamp)
        with self._lock:
            self.counts["received"] += 1
            view = self._view
            view.last_rx_ns = now
            if kind == "HEARTBEAT":
                if msg.get_srcComponent() != self.config.target_component:
                    return  # a camera or gimbal on the same system: not the autopilot
                view.heartbeat_ns = now
                view.armed = bool(msg.base_mode & _mav.MAV_MODE_FLAG_SAFETY_ARMED)
                view.custom_mode = int(msg.custom_mode)
                view.system_status = int(msg.system_status)
            elif kind == "PARAM_VALUE":
                name = str(msg.param_id)
                value = _mav.decode_param(
                    float(msg.param_value),
                    int(msg.param_type),
                    bytewise=self.profile.bytewise_params,
                )
                view.params[name] = (value, int(msg.param_type))
            elif kind == "COMMAND_ACK":
                view.acks[int(msg.command)] = int(msg.result)
                self.events.append(
                    LinkEvent(
                        "info",
                        "command_ack",
                        f"{_command_name(int(msg.command))}: "
                        f"{_mav.RESULT_NAMES.get(int(msg.result), str(msg.result))}",
                        {"command": int(msg.command), "result": int(msg.result)},
                    )
                )
            elif kind == "STATUSTEXT":
                text = str(msg.text)
                self.events.append(
                    LinkEvent("info", "statustext", text, {"severity": int(msg.severity)})
                )
            elif kind == "NAMED_VALUE_INT":
                view.named[str(msg.name)] = int(msg.value)
            elif kind == "EXTENDED_SYS_STATE":
                view.landed_state = int(msg.landed_state)
            elif kind == "ATTITUDE":
                view.roll_pitch_yaw = (float(msg.roll), float(msg.pitch), float(msg.yaw))
            elif kind == "LOCAL_POSITION_NED":
                if not view.odometry_seen and view.roll_pitch_yaw is not None:
                    self._put_pose(
                        (float(msg.x), float(msg.y), float(msg.z)),
                        view.roll_pitch_yaw,
                        msg.time_boot_ms / 1e3,
                        now,
                    )
            elif kind == "ODOMETRY":
                view.odometry_seen = True
                rpy = quat_to_euler(*(float(v) for v in msg.q))
                self._put_pose(
                    (float(msg.x), float(msg.y), float(msg.z)), rpy, msg.time_usec / 1e6, now
                )

    def _put_pose(
        self,
        ned: tuple[float, float, float],
        rpy: tuple[float, float, float],
        stamp_s: float,
        arrival_ns: int,
    ) -> None:
        if self.pose_slot is None:
            return
        x, y, z = ned_to_enu(*ned)
        phi, theta, psi = euler_ned_to_enu(*rpy)
        self.pose_slot.put((x, y, z, phi, theta, psi), stamp_s, arrival_ns)

    # ---- views (any thread) -------------------------------------------------------------
    def link_age_s(self) -> float | None:
        """Seconds since the last valid message from the vehicle (None: none yet)."""
        with self._lock:
            last = self._view.last_rx_ns
        return None if last is None else (time.monotonic_ns() - last) / 1e9

    def heartbeat_age_s(self) -> float | None:
        """Seconds since the vehicle's last HEARTBEAT (None: none yet)."""
        with self._lock:
            last = self._view.heartbeat_ns
        return None if last is None else (time.monotonic_ns() - last) / 1e9

    def link_ok(self) -> bool:
        """Whether the vehicle is talking: a message within the timeout, and a heartbeat
        within the timeout plus a heartbeat period (autopilots send them at 1 Hz, so a
        1 s timeout on heartbeats alone would flap)."""
        age, hb = self.link_age_s(), self.heartbeat_age_s()
        timeout = self.config.heartbeat_timeout_s
        return age is not None and hb is not None and age <= timeout and hb <= timeout + 1.5

    def vehicle_state(self) -> VehicleState:
        """The vehicle's own view: armed flag, mode and landed state (heartbeat-fresh or not:
        check ``heartbeat_age_s``)."""
        now = time.monotonic_ns()
        with self._lock:
            v = self._view
            heard = v.heartbeat_ns is not None
            return VehicleState(
                heartbeat_age_s=None if v.heartbeat_ns is None else (now - v.heartbeat_ns) / 1e9,
                armed=v.armed if heard else None,
                custom_mode=v.custom_mode if heard else None,
                in_attitude_mode=heard and v.custom_mode == self.profile.attitude_mode,
                system_status=v.system_status,
                landed_state=v.landed_state,
            )

    def vehicle_armed(self) -> bool:
        """Whether the vehicle's last heartbeat says armed."""
        with self._lock:
            return self._view.armed

    def in_attitude_mode(self) -> bool:
        """Whether the vehicle is in the mode that takes attitude targets."""
        with self._lock:
            return self._view.custom_mode == self.profile.attitude_mode

    @property
    def ready(self) -> bool:
        """Arming and the mode acknowledged, link fresh: take-off may begin."""
        return self.phase == "armed" and self.link_ok()

    def params_ok(self) -> bool:
        """Whether every required parameter was confirmed by a PARAM_VALUE."""
        return all(state == "ok" for state in self._param_state.values())

    def named_value(self, name: str) -> int | None:
        """The last NAMED_VALUE_INT ``name`` the vehicle sent."""
        with self._lock:
            return self._view.named.get(name)

    def snapshot_counts(self) -> dict[str, int]:
        """Messages received, sent and refused, by kind."""
        with self._lock:
            out = dict(self.counts)
        out["sent_attitude_targets"] = self.sent
        return out

    # ---- requests from the loop ------------------------------------------------------
    def check_arm(self) -> None:
        """Raises ``ValueError`` with one line when the vehicle may not be armed."""
        if not self.link_ok():
            age = self.heartbeat_age_s()
            seen = "no heartbeat yet" if age is None else f"last heartbeat {age:.1f} s ago"
            raise ValueError(f"arm: no link to the {self.profile.kind} vehicle ({seen})")
        missing = [
            f"{p.name} ({p.why})"
            for p in self.profile.params
            if self._param_state.get(p.name) != "ok"
        ]
        if missing:
            raise ValueError(f"arm: parameter not confirmed: {missing[0]}")

    def request_arm(self) -> None:
        """Starts the sequence: (stream), attitude mode, arm; each step waits for its ack."""
        mode_p2, mode_p3 = self.profile.set_mode_params
        self._sequence = [
            (
                "mode",
                _mav.MAV_CMD_DO_SET_MODE,
                (_mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode_p2, mode_p3),
            ),
            ("arm", _mav.MAV_CMD_COMPONENT_ARM_DISARM, (1.0, 0.0, 0.0)),
        ]
        self._pending = None
        self._sequence_started_ns = time.monotonic_ns()
        self.phase = "arming"
        self._seen_armed = False

    def request_disarm(self, *, force: bool = False) -> None:
        """Disarms (``force``: at once, also in the air: an estop)."""
        self._sequence = [
            (
                "disarm",
                _mav.MAV_CMD_COMPONENT_ARM_DISARM,
                (0.0, 21196.0 if force else 0.0, 0.0),
            )
        ]
        self._pending = None
        self._sequence_started_ns = time.monotonic_ns()
        self.phase = "disarming"
        if force:  # an estop does not wait for the loop's next turn
            self._step_sequence(time.monotonic_ns())

    # ---- per tick (loop thread) ----------------------------------------------------------
    def send_tick(
        self,
        command: Any,
        *,
        motors_on: bool,
        psi_estimate: float,
        dt: float,
    ) -> None:
        """Sends this tick's SET_ATTITUDE_TARGET, then the slower traffic.

        Args:
            command: The controller's command (layout CMD): φd, θd, yaw rate, u1, u4.
            motors_on: Whether the flight wants thrust; off sends level, zero thrust.
            psi_estimate: The current yaw estimate, rad (the setpoint starts there).
            dt: The tick, s (the yaw rate is integrated over it).
        """
        now = time.monotonic_ns()
        self._period_ns = int(dt * 1e9)
        if not self.setpoints_enabled:
            self._stream_since_ns = None
            self._slow_traffic(now)
            return
        if self._stream_since_ns is None:
            self._stream_since_ns = now
        if motors_on:
            rate = command[2]
            if math.isfinite(rate):
                self.yaw_sp = wrap_angle(self.yaw_sp + rate * dt)
            q, thrust, fixed = attitude_target(
                command[0],
                command[1],
                self.yaw_sp,
                command[3],
                thrust_map=self.thrust_map,
                signs=self.signs,
                tilt_max=self.tilt_max,
            )
            if fixed:
                self._count("clamped")
        else:
            self.yaw_sp = psi_estimate if math.isfinite(psi_estimate) else 0.0
            q = euler_to_quat(*euler_enu_to_ned(0.0, 0.0, self.yaw_sp))
            thrust = 0.0
        self.mav.set_attitude_target_send(
            _boot_ms(self.opened_ns, now),
            self.config.target_system,
            self.config.target_component,
            _mav.ATTITUDE_TYPE_MASK,
            q,
            0.0,
            0.0,
            0.0,
            thrust,
        )
        self.sent += 1
        self.last_send_ns = now
        self._slow_traffic(now)

    def forward_pose(self, pose: tuple[float, ...], stamp_s: float) -> None:
        """Sends a mocap pose to the vehicle's own estimator (``forward_mocap``)."""
        mode = self.config.forward_mocap
        if mode == "none":
            return
        n, e, d = enu_to_ned(pose[0], pose[1], pose[2])
        roll, pitch, yaw = euler_enu_to_ned(pose[3], pose[4], pose[5])
        usec = int(stamp_s * 1e6) & 0xFFFFFFFFFFFFFFFF
        if mode == "att_pos_mocap":
            self.mav.att_pos_mocap_send(usec, euler_to_quat(roll, pitch, yaw), n, e, d)
        else:
            self.mav.vision_position_estimate_send(usec, n, e, d, roll, pitch, yaw)

    def _slow_traffic(self, now: int) -> None:
        if now >= self._next_heartbeat_ns:
            self._next_heartbeat_ns = now + 1_000_000_000
            self.mav.heartbeat_send(_mav.MAV_TYPE_GCS, 8, 0, 0, _mav.MAV_STATE_ACTIVE)  # 8: INVALID
        self._check_params(now)
        self._step_sequence(now)
        self._watch(now)

    def _check_params(self, now: int) -> None:
        with self._lock:
            heard = dict(self._view.params)
        for req in self.profile.params:
            state = self._param_state[req.name]
            got = heard.get(req.name)
            if got is not None:
                value, ptype = got
                if req.satisfied(value):
                    if state != "ok":
                        self._param_state[req.name] = "ok"
                        self.events.append(
                            LinkEvent("info", "param_ok", f"{req.name} = {value:g} confirmed")
                        )
                    continue
                if state == "ok":  # it changed under us (someone set it back)
                    self._param_state[req.name] = "unknown"
            if got is None and now < self._param_next_ns:
                continue
            if got is not None and state == "setting" and now < self._param_next_ns:
                continue  # a PARAM_SET is on its way; its PARAM_VALUE will tell
            if got is None:
                self.mav.param_request_read_send(
                    self.config.target_system,
                    self.config.target_component,
                    req.name.encode(),
                    -1,
                )
            else:
                value, ptype = got
                wanted = req.wanted(value)
                self._param_state[req.name] = "setting"
                self.events.append(
                    LinkEvent(
                        "info", "param_set", f"{req.name}: {value:g} -> {wanted:g} ({req.why})"
                    )
                )
                self.mav.param_set_send(
                    self.config.target_system,
                    self.config.target_component,
                    req.name.encode(),
                    _mav.encode_param(wanted, ptype, bytewise=self.profile.bytewise_params),
                    ptype,
                )
        if now >= self._param_next_ns:
            self._param_next_ns = now + int(PARAM_RETRY_S * 1e9)

    def _step_sequence(self, now: int) -> None:
        if self.phase == "arming" and self._pending is None and self._sequence:
            # PX4 takes OFFBOARD only after a second of setpoints: wait for the stream.
            since = self._stream_since_ns
            streamed = 0.0 if since is None else (now - since) / 1e9
            if self._sequence[0][0] == "mode" and streamed < self.profile.stream_before_mode_s:
                return
        if self._pending is None:
            if not self._sequence:
                return
            name, command, params = self._sequence.pop(0)
            with self._lock:
                self._view.acks.pop(command, None)
            self._send_command(command, params)
            self._pending = (name, command, params, now, 1)
            self._refusal = ""
            return
        name, command, params, sent_ns, tries = self._pending
        with self._lock:
            result = self._view.acks.pop(command, None)
        if result is not None and result != _mav.MAV_RESULT_ACCEPTED:
            # A refusal may be temporary (PX4 counts the setpoint stream itself): ask
            # again after the retry time, at most ACK_RETRIES times in all.
            self._refusal = f"refused ({_mav.RESULT_NAMES.get(result, str(result))})"
            if tries >= ACK_RETRIES:
                self._sequence_failed(name, f"{self._refusal}, {tries} tries")
            return
        if result is None:
            if (now - sent_ns) / 1e9 < ACK_TIMEOUT_S:
                return
            if tries >= ACK_RETRIES:
                self._sequence_failed(name, self._refusal or f"no COMMAND_ACK, {tries} tries")
                return
            self._send_command(command, params)
            self._pending = (name, command, params, now, tries + 1)
            return
        self._pending = None
        if not self._sequence:
            if self.phase == "arming":
                self.phase = "armed"
                self.events.append(
                    LinkEvent(
                        "info",
                        "vehicle_ready",
                        f"armed in {self.profile.attitude_mode_name}",
                    )
                )
            elif self.phase == "disarming":
                self.phase = "idle"
                self.events.append(LinkEvent("info", "vehicle_disarmed", "disarm accepted"))

    def _sequence_failed(self, name: str, why: str) -> None:
        self._sequence = []
        self._pending = None
        failed = self.phase
        self.phase = "idle"
        self.events.append(
            LinkEvent("fault", f"{name}_failed", f"{name}: {why}", {"phase": failed})
        )

    def _send_command(self, command: int, params: tuple[float, ...]) -> None:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self.mav.command_long_send(
            self.config.target_system, self.config.target_component, command, 0, *p
        )

    def _watch(self, now: int) -> None:
        """Vehicle-side changes the loop must hear about (once each, on the edge)."""
        counts = self.snapshot_counts()
        for what in ("bad_data", "foreign_system", "unexpected"):
            n = counts.get(what, 0)
            if (
                n
                and n != self._announced.get(what)
                and now >= self._announced.get(what + "_next", 0)
            ):
                self._announced[what] = n
                self._announced[what + "_next"] = now + 1_000_000_000
                self.events.append(
                    LinkEvent(
                        "fault",
                        f"mavlink_{what}",
                        f"{n} MAVLink {what.replace('_', ' ')} message(s) so far, ignored",
                        {"count": n},
                    )
                )
        if self.phase != "armed":
            return
        armed, in_mode = self.vehicle_armed(), self.in_attitude_mode()
        if armed and in_mode:
            self._seen_armed = True  # the heartbeat (1 Hz) has caught up with the acks
            self._announced.pop("mode", None)
        if not self._seen_armed or not self.link_ok():
            return
        if not armed:
            self.phase = "idle"
            self._seen_armed = False
            self.events.append(
                LinkEvent("fault", "vehicle_disarmed", "the vehicle disarmed on its own")
            )
        elif not in_mode:
            with self._lock:
                mode = self._view.custom_mode
            if self._announced.get("mode") != mode:
                self._announced["mode"] = mode
                self.events.append(
                    LinkEvent(
                        "fault",
                        "vehicle_mode",
                        f"the vehicle left {self.profile.attitude_mode_name} (custom mode {mode})",
                    )
                )

    def close(self) -> None:
        """Stops the receiver and closes the link."""
        self._stop.set()
        self._thread.join(timeout=1.0)
        try:
            self.conn.close()
        except Exception:
            _log.debug("close failed", exc_info=True)


def _boot_ms(opened_ns: int, now_ns: int) -> int:
    return ((now_ns - opened_ns) // 1_000_000) & 0xFFFFFFFF


def _command_name(command: int) -> str:
    return {
        _mav.MAV_CMD_COMPONENT_ARM_DISARM: "COMPONENT_ARM_DISARM",
        _mav.MAV_CMD_DO_SET_MODE: "DO_SET_MODE",
    }.get(command, str(command))

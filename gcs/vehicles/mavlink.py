"""The MAVLink vehicle: a real (or emulated) autopilot behind one link.

The link is a façade over pure state machines, each a function of time and inputs with its
own unit tests: :mod:`~gcs.vehicles._handlers` (what each message does to the view of the
vehicle), :mod:`~gcs.vehicles._params` (parameter sync), :mod:`~gcs.vehicles._sequence`
(arm, mode and disarm with ack, retry and timeout) and :mod:`~gcs.vehicles._streams`
(asking for the messages read and measuring their rates). What is left here is I/O.

Threads. A receiver thread owns every read and every link error: it reads datagrams (or
the TCP stream) itself, drops what comes from another address than the vehicle's once its
first heartbeat pinned it (cheaply, unparsed), parses the rest (pymavlink, ~10 µs a
message) and keeps the newest heartbeat, parameters, acks and the vehicle's own pose,
handed to the loop through a lock and a bounded event deque. It reconnects a dead TCP
link; a write that fails in the tick is counted, never raised. It also stays off the GIL
from just before each tick until that tick's setpoint is out (:meth:`_wait_out_tick`),
and spends at most :data:`RX_DUTY` of its time parsing, so a flood cannot starve the loop.
The loop thread does all the sending: one SET_ATTITUDE_TARGET per tick, as soon as the
command exists, then HEARTBEAT at 1 Hz, stream requests, parameter checks and the arming
sequence.

What goes on the wire is what the paper's autopilot takes: desired roll and pitch, a yaw
setpoint (the controller's yaw-rate command integrated, at most 0.35 rad ahead of the
measured yaw: :func:`~gcs.vehicles._frames.yaw_setpoint`) and thrust, as a quaternion with
all three body rates ignored (type mask 7) and a normalised thrust (:class:`ThrustMap`).
Frames are converted here only (:mod:`gcs.core.frames`, :mod:`gcs.vehicles._frames`).
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import errno
import logging
import math
import select
import socket
import threading
import time
from collections.abc import Callable
from typing import Any, Literal

from gcs.core._validate import check_range
from gcs.core.frames import (
    enu_to_ned,
    euler_enu_to_ned,
    euler_ned_to_enu,
    euler_to_quat,
    ned_to_enu,
)
from gcs.mocap.gating import PoseSlot
from gcs.vehicles import _mav
from gcs.vehicles._events import LinkEvent
from gcs.vehicles._frames import AttitudeSigns, ThrustMap, attitude_target, yaw_setpoint
from gcs.vehicles._handlers import HANDLERS, PoseFix, VehicleView
from gcs.vehicles._params import ParamRead, ParamSync
from gcs.vehicles._sequence import CommandSequence, CommandStep
from gcs.vehicles._streams import (
    DataStreamRequest,
    IntervalRequest,
    RateMeter,
    StreamRequests,
    wants_for,
)
from gcs.vehicles.battery import BatteryConfig, BatteryMonitor
from gcs.vehicles.forward import MavlinkForwarder, check_forward_url
from gcs.vehicles.health import (
    EstimatorHealth,
    EstimatorWatch,
    VehicleHealth,
    stale_estimator,
    vehicle_health,
)

__all__ = ["HEARTBEAT_TIMEOUT_S", "LinkEvent", "MavlinkConfig", "MavlinkLink", "VehicleState"]

_log = logging.getLogger(__name__)
ForwardMocap = Literal["none", "att_pos_mocap", "vision"]

HEARTBEAT_TIMEOUT_S = 3.0
POLL_LIMIT = 256  # datagrams read per pass at most
POLL_BUDGET_S = 0.002  # and at most this long before checking the tick guard again
RX_DUTY = 0.3  # the receiver parses at most this fraction of the time; the rest is dropped
RECEIVE_BUFFER_BYTES = 1 << 20
TICK_GUARD_NS = 400_000  # the receiver keeps off the GIL this long before a tick
TICK_WORK_NS = 1_500_000  # a tick's work after its setpoint (publish, record): p99 ~2 ms
RECONNECT_S = 1.0  # a dead TCP link is dialled again this often, on the receiver thread
BAD_DATA_GRACE_S = 2.0  # bad bytes this soon after the first heartbeat are the connect's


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
            3 s by default: both firmwares send exactly one heartbeat a second, so a 1 s
            timeout flaps on ordinary jitter; three periods ride out two lost heartbeats
            on a lossy radio. Pose freshness is judged apart (the mocap hold, 50 ms).
        hover_throttle: Normalised thrust that holds m·g, (0, 1).
        thrust_exponent: Thrust curve exponent (:class:`ThrustMap`).
        attitude_sign: ``normal`` or ``mirrored`` roll/pitch command frame.
        forward_mocap: Send each mocap pose to the vehicle as ``att_pos_mocap``
            (PX4) or ``vision`` (VISION_POSITION_ESTIMATE, ArduPilot), or ``none``.
        signing_key: The 32-byte MAVLink 2 signing key shared with the vehicle, or None
            (unsigned). With a key, every message out is signed and an unsigned or
            wrongly signed message in is dropped and counted (``bad_signature``).
        forward: Other ground stations (QGroundControl, MAVProxy) to relay the vehicle
            to, as pymavlink URLs (:mod:`gcs.vehicles.forward`).
        forward_allow: Message types or MAV_CMD names from them that always pass.
        battery: The pack and its low-battery thresholds (:mod:`gcs.vehicles.battery`).
    """

    url: str
    autopilot: _mav.AutopilotKind = "px4"
    system_id: int = 255
    component_id: int = 190
    target_system: int = 1
    target_component: int = 1
    heartbeat_timeout_s: float = HEARTBEAT_TIMEOUT_S
    hover_throttle: float = 0.5
    thrust_exponent: float = 1.0
    attitude_sign: Literal["normal", "mirrored"] = "normal"
    forward_mocap: ForwardMocap = "none"
    signing_key: bytes | None = dataclasses.field(default=None, repr=False)
    forward: tuple[str, ...] = ()
    forward_allow: tuple[str, ...] = ()
    battery: BatteryConfig = dataclasses.field(default_factory=BatteryConfig)

    def __post_init__(self) -> None:
        _mav.profile(self.autopilot)
        for url in self.forward:
            check_forward_url(url)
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
        if self.signing_key is not None and (
            not isinstance(self.signing_key, bytes) or len(self.signing_key) != 32
        ):
            raise ValueError("mavlink signing_key must be 32 bytes (64 hex digits)")
        if self.forward_mocap not in ("none", "att_pos_mocap", "vision"):
            raise ValueError(
                f"mavlink forward_mocap must be none, att_pos_mocap or vision, "
                f"got {self.forward_mocap!r}"
            )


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
        in_loss_failsafe: Armed in the autopilot's own setpoint-loss failsafe (PX4: its
            offboard-loss Hold or Land, failsafe flagged), which a stream that comes back
            hands over to again.
    """

    heartbeat_age_s: float | None
    armed: bool | None
    custom_mode: int | None
    in_attitude_mode: bool
    system_status: int
    landed_state: int | None
    in_loss_failsafe: bool = False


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
        self.unread: collections.Counter[str] = collections.Counter()  # by message type
        self.foreign: collections.Counter[int] = collections.Counter()  # by system id
        # Called on the receiver thread with (name, fields, stamp_ns) for each message
        # from the vehicle (a recorder); empty: nothing is converted.
        self.message_observers: list[Any] = []
        self.events: collections.deque[LinkEvent] = collections.deque(maxlen=1000)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._view = VehicleView(
            bytewise_params=self.profile.bytewise_params,
            autopilot_component=config.target_component,
            needs_position=pose_slot is not None,
        )
        mavutil = _mav.mavutil()
        self._mavlink = mavutil.mavlink
        try:
            self.conn = mavutil.mavlink_connection(
                config.url,
                source_system=config.system_id,
                source_component=config.component_id,
                dialect=_mav.DIALECT,
                autoreconnect=False,  # reconnecting is the receiver's job, never the tick's
            )
        except Exception as exc:
            raise ValueError(f"mavlink {config.url!r}: cannot open ({exc})") from None
        self.mav = self.conn.mav
        self.mav.robust_parsing = True
        self._fresh_expected = self.mav.expected_length  # the parser's state with no bytes
        if config.signing_key is not None:
            # pymavlink's signing: outgoing signed; incoming unsigned or badly signed
            # messages rejected (robust parsing turns them into BAD_DATA, counted here).
            self.conn.setup_signing(
                config.signing_key, sign_outgoing=True, allow_unsigned_callback=_refuse_unsigned
            )
        self._kind: Literal["udp", "tcp", "other"] = "other"
        port = getattr(self.conn, "port", None)
        if isinstance(port, socket.socket):
            self._kind = "udp" if port.type == socket.SOCK_DGRAM else "tcp"
        if self._kind == "udp":
            assert isinstance(port, socket.socket)
            # ~3 s of the vehicle's stream: a stalled process loses no ack or status text.
            with contextlib.suppress(OSError):
                port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
            if not getattr(self.conn, "udp_server", True):
                self.bound = _bind_toward(port, self.conn.destination_addr)
        self.pinned: Any = None  # the vehicle's address, from its first valid heartbeat
        self._heard_first_ns: int | None = None
        self._reconnect_ns = 0
        self.opened_ns = time.monotonic_ns()
        self.yaw_sp = 0.0
        # False: send_tick sends no SET_ATTITUDE_TARGET at all (heartbeats, parameters and
        # commands still go), for a controller that must look at a vehicle before touching it.
        self.setpoints_enabled = True
        self._stream_since_ns: int | None = None
        self.sent = 0
        self.last_send_ns = 0
        self._next_heartbeat_ns = 0
        self.params = ParamSync(self.profile.params)
        self.sequence = CommandSequence(
            stream_before_mode_s=self.profile.stream_before_mode_s,
            mode_name=self.profile.attitude_mode_name,
        )
        self.streams = StreamRequests(
            wants_for(config.autopilot, pose=pose_slot is not None), kind=config.autopilot
        )
        self.rates = RateMeter()
        self.battery = BatteryMonitor(config.battery)
        self.estimator = EstimatorWatch()
        self._seen_armed = False
        self._announced: set[str] = set()
        self._bad_baseline: int | None = None
        self._faults: set[str] = set()  # raised by the link, cleared when their cause clears
        self._period_ns = 0
        self._rx_busy_ns = 0
        self._rx_window_ns = time.monotonic_ns()
        self.forwarder: MavlinkForwarder | None = None
        if config.forward:
            try:
                self.forwarder = MavlinkForwarder(
                    config.forward,
                    to_vehicle=self._write_frame,
                    in_control=self.in_control,
                    events=self.events,
                    allow=frozenset(config.forward_allow),
                    before_tick=self._wait_between_ticks,
                    system_id=config.system_id,
                )
            except BaseException:
                self.conn.close()
                raise
        self._thread = threading.Thread(target=self._receive, name="gcs-mavlink-rx", daemon=True)
        self._thread.start()

    @property
    def phase(self) -> Literal["idle", "arming", "armed", "disarming"]:
        """Where the arming sequence is: idle, arming, armed or disarming."""
        return self.sequence.phase

    # ---- receiving (receiver thread) ---------------------------------------------------
    def _receive(self) -> None:
        while not self._stop.is_set():
            fd = self._fd()
            try:
                if fd is not None:
                    select.select([fd], [], [], 0.05)
                else:
                    time.sleep(0.002 if self._kind == "other" else 0.05)
            except (OSError, ValueError):  # closed under us
                if self._stop.is_set():
                    return
                time.sleep(0.05)
            if self._stop.is_set():
                return
            self._wait_out_tick()
            try:
                self.poll()
            except Exception:  # whatever the link throws stays on this thread
                _log.debug("mavlink receive failed", exc_info=True)
                self._count("link_errors")
                time.sleep(0.05)

    def _fd(self) -> int | None:
        if self._kind == "other":
            return getattr(self.conn, "fd", None)
        port = getattr(self.conn, "port", None)
        return port.fileno() if isinstance(port, socket.socket) and port.fileno() >= 0 else None

    def _wait_between_ticks(self) -> None:
        """Sleeps (GIL released) until the loop is between ticks: TICK_WORK_NS after a
        tick's setpoint went out (the rest of its work) and not within TICK_GUARD_NS of the
        next. Work that can wait a few ms (the forwarder's) runs there."""
        for _ in range(3):
            period, last = self._period_ns, self.last_send_ns
            if period <= 0 or last <= 0:
                return
            since = time.monotonic_ns() - last
            if since > 2 * period:
                return  # no tick is sending (setpoints off, loop stalled)
            if since < TICK_WORK_NS:
                time.sleep((TICK_WORK_NS - since) / 1e9)
                continue
            if since < period - TICK_GUARD_NS:
                return
            self._wait_out_tick()

    def _wait_out_tick(self) -> None:
        """Sleeps (GIL released) from TICK_GUARD_NS before the next tick until its setpoint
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
        """Reads what has arrived, without waiting; returns the messages handled.

        Bounded in count and time, so a flood (or a stream of garbage) costs at most
        ``budget_s`` a pass, and at most :data:`RX_DUTY` of the receiver's time in parsing:
        beyond that, datagrams are read and dropped unparsed (``rx_dropped``).
        """
        if self._kind == "udp":
            return self._poll_udp(limit, budget_s)
        if self._kind == "tcp":
            return self._poll_tcp(budget_s)
        return self._poll_other(limit, budget_s)

    def _over_duty(self, now: int) -> bool:
        if now - self._rx_window_ns > 100_000_000:
            self._rx_window_ns, self._rx_busy_ns = now, 0
        return self._rx_busy_ns > RX_DUTY * 100_000_000

    def _poll_udp(self, limit: int, budget_s: float) -> int:
        port = self.conn.port
        start = time.perf_counter_ns()
        deadline = start + int(budget_s * 1e9)
        handled = 0
        for i in range(limit):
            try:
                data, addr = port.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # ECONNREFUSED: an ICMP from a vehicle not up yet
                if exc.errno != errno.ECONNREFUSED:
                    self._count("link_errors")
                break
            if self.pinned is not None and addr != self.pinned:
                self._count("foreign_address")
                continue
            t0 = time.thread_time_ns()  # this thread's CPU: waiting for the GIL is not parsing
            if self._over_duty(time.monotonic_ns()):
                self._count("rx_dropped")
                continue
            if self.pinned is None and getattr(self.conn, "udp_server", False):
                self.conn.clients.add(addr)  # pymavlink's udpin answers whoever talked
                self.conn.clients_last_alive[addr] = time.time()
            handled += self._parse(data, addr)
            self._end_datagram()
            self._rx_busy_ns += time.thread_time_ns() - t0
            if time.perf_counter_ns() > deadline:
                break
            if i % 8 == 7:
                self._wait_out_tick()
        return handled

    def _poll_tcp(self, budget_s: float) -> int:
        port = self.conn.port
        now = time.monotonic_ns()
        if port is None:
            if now >= self._reconnect_ns:
                self._reconnect_ns = now + int(RECONNECT_S * 1e9)
                self._reconnect()
            return 0
        deadline = time.perf_counter_ns() + int(budget_s * 1e9)
        handled = 0
        for _ in range(64):
            try:
                data = port.recv(4096)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # ECONNRESET, EPIPE: the vehicle's end died
                self._drop_tcp("reset")
                break
            if not data:
                self._drop_tcp("closed")
                break
            handled += self._parse(data, None)
            if time.perf_counter_ns() > deadline:
                break
        return handled

    def _drop_tcp(self, why: str) -> None:
        self._count("link_errors")
        with contextlib.suppress(OSError):
            self.conn.port.close()
        self.conn.port = None  # the tick's writes see None and send nothing
        self._reconnect_ns = time.monotonic_ns() + int(RECONNECT_S * 1e9)
        self.events.append(LinkEvent("info", "link_dropped", f"TCP link {why}; redialling"))

    def _reconnect(self) -> None:
        conn = self.conn
        conn.retries = 0  # one try now; the next one after RECONNECT_S
        try:
            conn.do_connect()
        except OSError as exc:
            conn.port = None
            self._count("link_errors")
            _log.debug("mavlink reconnect: %s", exc)
            return
        conn.fd = conn.port.fileno()
        self.events.append(LinkEvent("info", "link_redialled", "TCP link connected again"))

    def _poll_other(self, limit: int, budget_s: float) -> int:
        deadline = time.perf_counter() + budget_s
        n = 0
        for _ in range(limit):
            try:
                msg = self.conn.recv_msg()
            except Exception:  # a frame the parser chokes on, or a closed port
                self._count("bad_data")
                continue
            if msg is None:
                break
            n += self._handle(msg, None)
            if time.perf_counter() > deadline:
                break
        return n

    def _end_datagram(self) -> None:
        """Forgets what a UDP datagram left in the parser: a datagram carries whole frames,
        so a remainder is a truncated frame, and kept it would swallow the start of the
        next datagram's first frame (a good HEARTBEAT after a cut one was lost whole)."""
        mav = self.mav
        if len(mav.buf) - mav.buf_index > 0:
            self._count("bad_data")
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = self._fresh_expected

    def _parse(self, data: bytes, addr: Any) -> int:
        rejected = self.mav.signing.reject_count if self.config.signing_key else 0
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:  # a frame the parser chokes on
            self._count("bad_data")
            return 0
        if self.config.signing_key and self.mav.signing.reject_count != rejected:
            self._count("bad_signature", self.mav.signing.reject_count - rejected)
            msgs = [m for m in msgs if m.get_type() != "BAD_DATA"]
        n = 0
        for msg in msgs:
            n += self._handle(msg, addr)
        return n

    def _count(self, what: str, n: int = 1) -> None:
        with self._lock:
            self.counts[what] += n

    def _handle(self, msg: Any, addr: Any) -> int:
        try:
            return self._on_message(msg, addr)
        except Exception:
            _log.exception("mavlink: handling %s failed", msg.get_type())
            self._count("bad_data")
            return 0

    def _on_message(self, msg: Any, addr: Any) -> int:
        kind = msg.get_type()
        now = time.monotonic_ns()
        if kind == "BAD_DATA" or kind.startswith("UNKNOWN_"):
            # UNKNOWN_n: an id the dialect lacks, so pymavlink could not check its CRC:
            # noise that happened to start like a frame, or a message we cannot read.
            self._count("bad_data")
            return 0
        if msg.get_srcSystem() != self.config.target_system:
            with self._lock:
                self.foreign[msg.get_srcSystem()] += 1
                self.counts["foreign_system"] += 1
            return 0
        if self.forwarder is not None:  # every message of the vehicle's, read here or not
            self.forwarder.from_vehicle(msg.get_msgbuf())
        handler = HANDLERS.get(kind)
        if handler is None:
            with self._lock:
                self.unread[kind] += 1
                self.counts["unread"] += 1
            return 0
        if (
            kind == "HEARTBEAT"
            and self.pinned is None
            and addr is not None
            and msg.get_srcComponent() == self.config.target_component
        ):
            self._pin(addr)
        if self.message_observers:  # the flight log's /vehicle/NAME channels
            fields = msg.to_dict()
            stamp = time.time_ns()
            for observer in self.message_observers:
                observer(kind, fields, stamp)
        with self._lock:
            self.counts["received"] += 1
            view = self._view
            view.last_rx_ns = now
            view.arrivals[kind] = view.arrivals.get(kind, 0) + 1
            outcome = handler(view, msg, now)
            if kind == "HEARTBEAT" and self._heard_first_ns is None and view.heartbeat_ns:
                self._heard_first_ns = now
        if isinstance(outcome, LinkEvent):
            self.events.append(outcome)
        elif isinstance(outcome, PoseFix):
            self._put_pose(outcome, now)
        return 1

    def _pin(self, addr: Any) -> None:
        """The vehicle's address, from here on the only one heard (UDP)."""
        self.pinned = addr
        if getattr(self.conn, "udp_server", False):
            self.conn.clients = {addr}
            self.conn.clients_last_alive = {addr: time.time()}
        self.events.append(
            LinkEvent(
                "info", "vehicle_address", f"vehicle at {addr[0]}:{addr[1]}", {"port": addr[1]}
            )
        )

    def _put_pose(self, fix: PoseFix, arrival_ns: int) -> None:
        if self.pose_slot is None:
            return
        x, y, z = ned_to_enu(*fix.ned)
        phi, theta, psi = euler_ned_to_enu(*fix.rpy)
        self.pose_slot.put((x, y, z, phi, theta, psi), fix.stamp_s, arrival_ns)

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
        """Whether the vehicle is talking: its last heartbeat within ``heartbeat_timeout_s``
        (pose freshness is judged apart, by the mocap hold)."""
        hb = self.heartbeat_age_s()
        return hb is not None and hb <= self.config.heartbeat_timeout_s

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
                in_loss_failsafe=heard
                and v.armed
                and v.custom_mode in self.profile.loss_modes
                and v.system_status == _mav.MAV_STATE_CRITICAL,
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

    def battery_v(self) -> float | None:
        """The pack voltage the vehicle last reported (SYS_STATUS), V; None: not reported."""
        return self.battery.voltage_v

    def health(self) -> VehicleHealth:
        """The vehicle's health as it last reported it (battery current and charge, the
        estimator's level, RC, GPS, vision): :mod:`gcs.vehicles.health`."""
        now = time.monotonic_ns()
        estimator = self._estimator_now(now)
        with self._lock:
            v = self._view
            return vehicle_health(
                now_ns=now,
                sys_status=dict(v.sys_status),
                battery_status=dict(v.battery_status),
                estimator=estimator,
                rc_rssi=v.rc_rssi,
                gps=v.gps,
                rssi_full=100 if self.profile.kind == "px4" else 254,
            )

    def _estimator_now(self, now_ns: int) -> EstimatorHealth | None:
        """The estimator's last report, reduced and aged (:func:`stale_estimator`)."""
        with self._lock:
            health, at = self._view.estimator, self._view.estimator_ns
        message = "EKF_STATUS_REPORT" if self.profile.kind == "ardupilot" else "ESTIMATOR_STATUS"
        return stale_estimator(health, (now_ns - at) / 1e9, message=message)

    def in_control(self) -> bool:
        """Whether the controller is flying the vehicle (arming, armed, or streaming to it
        armed in its attitude mode): other ground stations' commands are filtered then."""
        if self.sequence.phase != "idle":
            return True
        with self._lock:
            armed, mode = self._view.armed, self._view.custom_mode
        return self.setpoints_enabled and armed and mode == self.profile.attitude_mode

    def _write_frame(self, frame: bytes) -> None:
        """A frame another ground station sent, to the vehicle as it came (forwarder thread)."""
        try:
            self.conn.write(frame)
        except Exception:
            self._count("send_errors")

    def params_ok(self) -> bool:
        """Whether every required parameter was confirmed by a PARAM_VALUE."""
        return self.params.ok()

    def named_value(self, name: str) -> int | None:
        """The last NAMED_VALUE_INT ``name`` the vehicle sent."""
        with self._lock:
            return self._view.named.get(name)

    def snapshot_counts(self) -> dict[str, int]:
        """Messages received, sent, refused and dropped, by kind; unread types and foreign
        systems by name (``unread_GLOBAL_POSITION_INT``, ``foreign_sysid_254``)."""
        with self._lock:
            out = dict(self.counts)
            out.update({f"unread_{k}": n for k, n in self.unread.items()})
            out.update({f"foreign_sysid_{k}": n for k, n in self.foreign.items()})
        out["sent_attitude_targets"] = self.sent
        if self.forwarder is not None:
            out.update({f"forward_{k}": n for k, n in self.forwarder.counts.items()})
        return out

    def message_rates(self) -> dict[str, float]:
        """Measured rates of the messages read, Hz (over the last second or so)."""
        return dict(self.rates.rates)

    # ---- requests from the loop ------------------------------------------------------
    def check_arm(self) -> None:
        """Raises ``ValueError`` with one line when the vehicle may not be armed."""
        if not self.link_ok():
            age = self.heartbeat_age_s()
            seen = "no heartbeat yet" if age is None else f"last heartbeat {age:.1f} s ago"
            raise ValueError(f"arm: no link to the {self.profile.kind} vehicle ({seen})")
        missing = self.params.missing()
        if missing:
            p = missing[0]
            raise ValueError(f"arm: parameter not confirmed: {p.name} ({p.why})")
        short = self.streams.arm_shortfall(self.rates.rates, pose=self.pose_slot is not None)
        if short is not None:
            raise ValueError(f"arm: {short}")
        low = self.battery.arm_refusal()
        if low is not None:
            raise ValueError(low)
        estimator = self.estimator.arm_refusal()
        if estimator is not None:
            raise ValueError(estimator)

    def _mode_step(self) -> CommandStep:
        """DO_SET_MODE to the profile's attitude mode (OFFBOARD, GUIDED_NOGPS)."""
        mode_p2, mode_p3 = self.profile.set_mode_params
        return CommandStep(
            "mode",
            _mav.MAV_CMD_DO_SET_MODE,
            (_mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode_p2, mode_p3),
        )

    def request_arm(self) -> None:
        """Starts the sequence: (stream), attitude mode, arm; each step waits for its ack."""
        arm = CommandStep("arm", _mav.MAV_CMD_COMPONENT_ARM_DISARM, (1.0, 0.0, 0.0))
        self.sequence.start("arming", [self._mode_step(), arm])
        self._seen_armed = False

    def request_mode(self) -> None:
        """Asks for the attitude mode again, the vehicle being armed already (taking back a
        vehicle from its setpoint-loss failsafe); once acknowledged the phase is armed."""
        self.sequence.start("arming", [self._mode_step()])
        self._seen_armed = False

    def request_disarm(self, *, force: bool = False) -> None:
        """Disarms (``force``: at once, also in the air: an estop)."""
        p2 = _mav.FORCE_DISARM if force else 0.0
        self.sequence.start(
            "disarming", [CommandStep("disarm", _mav.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, p2, 0.0))]
        )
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
            self.yaw_sp = yaw_setpoint(self.yaw_sp, float(command[2]), dt, psi_estimate)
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
        self._send(
            self.mav.set_attitude_target_send,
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
            self._send(self.mav.att_pos_mocap_send, usec, euler_to_quat(roll, pitch, yaw), n, e, d)
        else:
            self._send(self.mav.vision_position_estimate_send, usec, n, e, d, roll, pitch, yaw)

    def _send(self, fn: Callable[..., Any], *args: Any) -> None:
        """Sends one message; a link error is counted here and dealt with on the receiver."""
        try:
            fn(*args)
        except Exception:
            self._count("send_errors")

    def _slow_traffic(self, now: int) -> None:
        if now >= self._next_heartbeat_ns:
            self._next_heartbeat_ns = now + 1_000_000_000
            # 8: MAV_AUTOPILOT_INVALID, as a ground station says
            self._send(self.mav.heartbeat_send, _mav.MAV_TYPE_GCS, 8, 0, 0, _mav.MAV_STATE_ACTIVE)
        acks = self._take_acks()
        for command, result in acks:
            if command == _mav.MAV_CMD_SET_MESSAGE_INTERVAL:
                self.streams.on_ack(None, result)
            else:
                self.sequence.on_ack(command, result)
        self._check_streams(now)
        self._check_params(now)
        self._step_sequence(now)
        self._watch(now)

    def _take_acks(self) -> list[tuple[int, int]]:
        with self._lock:
            acks, self._view.acks = self._view.acks, []
        return acks

    def _check_streams(self, now: int) -> None:
        with self._lock:
            arrivals = dict(self._view.arrivals)
        rates = self.rates.update(now, arrivals)
        requests, events = self.streams.step(now, link_up=self.link_ok(), rates=rates)
        self.events.extend(events)
        ts, tc = self.config.target_system, self.config.target_component
        for r in requests:
            if isinstance(r, IntervalRequest):
                self._send(
                    self.mav.command_long_send,
                    ts,
                    tc,
                    _mav.MAV_CMD_SET_MESSAGE_INTERVAL,
                    0,
                    float(r.msg_id),
                    float(r.interval_us),
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                )
            elif isinstance(r, DataStreamRequest):
                self._send(self.mav.request_data_stream_send, ts, tc, r.stream, r.hz, 1)

    def _check_params(self, now: int) -> None:
        with self._lock:
            heard = dict(self._view.params)
        sends, events = self.params.step(now, heard)
        self.events.extend(events)
        ts, tc = self.config.target_system, self.config.target_component
        for s in sends:
            if isinstance(s, ParamRead):
                self._send(self.mav.param_request_read_send, ts, tc, s.name.encode(), -1)
            else:
                raw = _mav.encode_param(
                    s.value, s.param_type, bytewise=self.profile.bytewise_params
                )
                self._send(self.mav.param_set_send, ts, tc, s.name.encode(), raw, s.param_type)

    def _step_sequence(self, now: int) -> None:
        since = self._stream_since_ns
        streamed = 0.0 if since is None else (now - since) / 1e9
        before = self.sequence.phase
        sends, events = self.sequence.step(now, streamed_s=streamed)
        for step in sends:
            p = [*step.params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
            self._send(
                self.mav.command_long_send,
                self.config.target_system,
                self.config.target_component,
                step.command,
                0,
                *p,
            )
        for ev in events:
            if ev.kind == "fault":
                self._faults.add(ev.name)
            self.events.append(ev)
        if before == "arming" and self.sequence.phase == "armed":
            self._clear("arm_failed", "mode_failed", "vehicle_disarmed")
        elif before == "disarming" and any(e.name == "vehicle_disarmed" for e in events):
            self._clear("disarm_failed", "vehicle_mode")

    def _clear(self, *names: str) -> None:
        for name in names:
            if name in self._faults:
                self._faults.discard(name)
                self.events.append(LinkEvent("clear", name, f"{name} is over"))

    def _announce_once(self, what: str, detail: str, data: dict[str, Any]) -> None:
        if what not in self._announced:
            self._announced.add(what)
            self.events.append(LinkEvent("info", what, detail, data))

    def _watch(self, now: int) -> None:
        """Vehicle-side changes the loop must hear about (once each, on the edge)."""
        with self._lock:
            unread = dict(self.unread)
            foreign = dict(self.foreign)
            counts = dict(self.counts)
            first = self._heard_first_ns
        if unread:
            kind = max(unread.items(), key=lambda kv: kv[1])[0]
            self._announce_once(
                "mavlink_unread",
                f"the vehicle sends message types the controller does not read ({kind} "
                "and others); counted in the link counts, otherwise ignored",
                {"types": sorted(unread)},
            )
        if foreign:
            self._announce_once(
                "mavlink_foreign_system",
                f"messages from other MAVLink systems ({', '.join(map(str, sorted(foreign)))}), "
                "e.g. a second ground station; counted, otherwise ignored",
                {"systems": sorted(foreign)},
            )
        if counts.get("foreign_address"):
            self._announce_once(
                "mavlink_foreign_address",
                "packets from another address than the vehicle's; counted and dropped",
                {"count": counts["foreign_address"]},
            )
        if counts.get("bad_signature"):
            self._announce_once(
                "mavlink_bad_signature",
                "unsigned or wrongly signed MAVLink messages; counted and dropped",
                {"count": counts["bad_signature"]},
            )
        if first is not None and now - first > BAD_DATA_GRACE_S * 1e9:
            bad = counts.get("bad_data", 0)
            if self._bad_baseline is None:
                self._bad_baseline = bad  # what the connect itself left behind
            elif bad > self._bad_baseline:
                self._announce_once(
                    "mavlink_bad_data",
                    "bytes the MAVLink parser could not take (noise on the link?); counted",
                    {"count": bad},
                )
        with self._lock:
            battery_mv = self._view.sys_status.get("battery_mv")
        estimator = self._estimator_now(now)
        for ev in [*self.battery.update(now, battery_mv), *self.estimator.update(estimator)]:
            if ev.kind == "fault":
                self._faults.add(ev.name)
            else:
                self._faults.discard(ev.name)
            self.events.append(ev)
        if "disarm_failed" in self._faults and self.link_ok() and not self.vehicle_armed():
            # The heartbeat says disarmed (PX4 "Disarmed by landing" after refusing ours):
            # what the disarm was for has happened.
            self._clear("disarm_failed")
        if self.sequence.phase != "armed":
            return
        armed, in_mode = self.vehicle_armed(), self.in_attitude_mode()
        if armed and in_mode:
            self._seen_armed = True  # the heartbeat (1 Hz) has caught up with the acks
            self._clear("vehicle_mode")
        if not self._seen_armed or not self.link_ok():
            return
        if not armed:
            self.sequence.phase = "idle"
            self._seen_armed = False
            self._faults.add("vehicle_disarmed")
            self.events.append(
                LinkEvent("fault", "vehicle_disarmed", "the vehicle disarmed on its own")
            )
        elif not in_mode and "vehicle_mode" not in self._faults:
            with self._lock:
                mode = self._view.custom_mode
            self._faults.add("vehicle_mode")
            self.events.append(
                LinkEvent(
                    "fault",
                    "vehicle_mode",
                    f"the vehicle left {self.profile.attitude_mode_name} (custom mode {mode})",
                )
            )

    def close(self) -> None:
        """Stops the receiver (and the forwarder) and closes the link."""
        self._stop.set()
        self._thread.join(timeout=1.0)
        if self.forwarder is not None:
            self.forwarder.close()
        try:
            self.conn.close()
        except Exception:
            _log.debug("close failed", exc_info=True)


def _bind_toward(port: socket.socket, destination: tuple[str, int]) -> str:
    """Binds an unbound UDP socket to the local address that routes to ``destination``
    (not 0.0.0.0: only the interface that reaches the vehicle hears our port)."""
    try:
        host = socket.gethostbyname(destination[0])
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.connect((host, destination[1]))  # no packet: only asks the routing table
            local = str(probe.getsockname()[0])
        port.bind((local, 0))
    except OSError:
        return ""
    return local


def _refuse_unsigned(mav: Any, msg_id: int) -> bool:
    """No message goes unsigned (with a callback, pymavlink counts each refusal)."""
    return False


def _boot_ms(opened_ns: int, now_ns: int) -> int:
    return ((now_ns - opened_ns) // 1_000_000) & 0xFFFFFFFF

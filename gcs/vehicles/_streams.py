"""Asking the vehicle for the messages the controller reads, and checking that they come.

Stock ArduPilot Copter streams nothing until asked (its stream-rate parameters default to
0), and PX4 streams its own defaults. So on link-up, and again whenever a rate falls off,
the link sends MAV_CMD_SET_MESSAGE_INTERVAL for each message it reads. Firmware that
ignores it (or refuses it) is asked with the older REQUEST_DATA_STREAM as well. The rates
that actually arrive are measured over the last second (:class:`RateMeter`); a shortfall
in what arming needs is the arm refusal, with the message, its rate and what fixes it.

Pure: time, link state and arrival counts come in; requests and events come out.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

from gcs.vehicles import _mav
from gcs.vehicles._events import LinkEvent

__all__ = [
    "CHECK_S",
    "DataStreamRequest",
    "IntervalRequest",
    "RateMeter",
    "StreamRequests",
    "StreamWant",
    "wants_for",
]

CHECK_S = 2.0  # a request gets this long to show in the measured rate, s
SHORT = 0.5  # a rate below this fraction of the one asked for has fallen off


@dataclasses.dataclass(frozen=True)
class StreamWant:
    """One message the link asks for.

    Attributes:
        name: Message name (``ATTITUDE``).
        msg_id: Its MAVLink id.
        hz: Rate asked for, Hz.
        stream: REQUEST_DATA_STREAM stream id (MAV_DATA_STREAM) that carries it, or None.
        ardupilot_group: ArduPilot's stream-rate parameter group that carries it
            (``EXTRA1`` → ``SRn_EXTRA1`` up to 4.6, ``MAVn_EXTRA1`` from 4.7), or "".
        optional: Asked for at link-up only, never again when short (a vehicle without
            GPS or RC sends no GPS_RAW_INT or RC_CHANNELS, and that is no fault).
    """

    name: str
    msg_id: int
    hz: float
    stream: int | None = None
    ardupilot_group: str = ""
    optional: bool = False


# MAV_DATA_STREAM ids (common.xml): the groups ArduPilot maps its SRn_/MAVn_ rates to.
STREAM_EXTENDED_STATUS = 2
STREAM_RC_CHANNELS = 3
STREAM_POSITION = 6
STREAM_EXTRA1 = 10
STREAM_EXTRA3 = 12

POSE_HZ = 120.0  # one pose per control tick
POSE_MIN_HZ = 25.0  # below this the estimator predicts more than it measures: no arming
HEALTH_HZ = 2.0
OPTIONAL_HZ = 1.0


def wants_for(kind: _mav.AutopilotKind, *, pose: bool) -> tuple[StreamWant, ...]:
    """What the link asks an autopilot for (``pose``: the vehicle's own pose is the mocap)."""
    health = (
        StreamWant("SYS_STATUS", 1, HEALTH_HZ, STREAM_EXTENDED_STATUS, "EXT_STAT"),
        StreamWant("EXTENDED_SYS_STATE", 245, HEALTH_HZ),
        # ArduPilot sends BATTERY_STATUS in its EXTRA3 group, GPS_RAW_INT in EXT_STAT.
        StreamWant("BATTERY_STATUS", 147, OPTIONAL_HZ, STREAM_EXTRA3, "EXTRA3", optional=True),
        StreamWant("RC_CHANNELS", 65, OPTIONAL_HZ, STREAM_RC_CHANNELS, "RC_CHAN", optional=True),
        StreamWant(
            "GPS_RAW_INT", 24, OPTIONAL_HZ, STREAM_EXTENDED_STATUS, "EXT_STAT", optional=True
        ),
    )
    poses: tuple[StreamWant, ...]
    estimator: tuple[StreamWant, ...]
    if kind == "ardupilot":
        poses = (
            StreamWant("ATTITUDE", 30, POSE_HZ, STREAM_EXTRA1, "EXTRA1"),
            StreamWant("LOCAL_POSITION_NED", 32, POSE_HZ, STREAM_POSITION, "POSITION"),
        )
        estimator = (StreamWant("EKF_STATUS_REPORT", 193, HEALTH_HZ, STREAM_EXTRA3, "EXTRA3"),)
    else:
        poses = (StreamWant("ODOMETRY", 331, POSE_HZ),)
        estimator = (StreamWant("ESTIMATOR_STATUS", 230, HEALTH_HZ),)
    return (*(poses if pose else ()), *health, *estimator)


# Sets of messages of which any one complete set is a pose.
POSE_SETS = (("ODOMETRY",), ("ATTITUDE", "LOCAL_POSITION_NED"))


@dataclasses.dataclass(frozen=True)
class IntervalRequest:
    """MAV_CMD_SET_MESSAGE_INTERVAL: ``msg_id`` every ``interval_us`` µs."""

    msg_id: int
    interval_us: int


@dataclasses.dataclass(frozen=True)
class DataStreamRequest:
    """REQUEST_DATA_STREAM: stream ``stream`` at ``hz`` (the fallback)."""

    stream: int
    hz: int


class RateMeter:
    """Message rates from arrival counts, over windows of at least ``window_s``.

    Args:
        window_s: Shortest window a rate is measured over, s.
    """

    def __init__(self, *, window_s: float = 1.0) -> None:
        self.window_ns = int(window_s * 1e9)
        self._last_ns: int | None = None
        self._last: dict[str, int] = {}
        self.rates: dict[str, float] = {}

    def update(self, now_ns: int, counts: Mapping[str, int]) -> dict[str, float]:
        """Takes the running arrival counts by message name; returns the rates, Hz."""
        if self._last_ns is None:
            self._last_ns, self._last = now_ns, dict(counts)
            return self.rates
        span = now_ns - self._last_ns
        if span < self.window_ns:
            return self.rates
        self.rates = {
            name: (n - self._last.get(name, 0)) * 1e9 / span for name, n in counts.items()
        }
        self._last_ns, self._last = now_ns, dict(counts)
        return self.rates


class StreamRequests:
    """When to ask for which message, and what is short.

    Args:
        wants: The messages, rates and fallbacks (:func:`wants_for`).
        kind: The autopilot (the fix named in a shortfall differs).
        check_s: Time a request gets before its rate is judged, s.
    """

    def __init__(
        self, wants: tuple[StreamWant, ...], *, kind: _mav.AutopilotKind, check_s: float = CHECK_S
    ) -> None:
        self.wants = wants
        self.kind = kind
        self.check_ns = int(check_s * 1e9)
        self._up = False
        self._asked_ns: int | None = None
        self._rounds = 0
        self.fallback = False  # REQUEST_DATA_STREAM sent too
        self.refused: set[int] = set()  # message ids whose interval request was refused
        self._announced = False

    def on_ack(self, msg_id: int | None, result: int) -> None:
        """An ack of SET_MESSAGE_INTERVAL (``msg_id`` when known): a refusal means fallback."""
        if result != _mav.MAV_RESULT_ACCEPTED:
            self.fallback = True
            if msg_id is not None:
                self.refused.add(msg_id)

    def short(self, rates: Mapping[str, float]) -> list[StreamWant]:
        """The wants whose measured rate is below half the rate asked for (optional ones
        aside)."""
        return [w for w in self.wants if not w.optional and rates.get(w.name, 0.0) < SHORT * w.hz]

    def step(
        self, now_ns: int, *, link_up: bool, rates: Mapping[str, float]
    ) -> tuple[list[IntervalRequest | DataStreamRequest], list[LinkEvent]]:
        """Advances to ``now_ns``; returns the requests to send now and the events."""
        out: list[IntervalRequest | DataStreamRequest] = []
        events: list[LinkEvent] = []
        if not link_up:
            self._up = False
            return out, events
        if not self._up:  # link-up (first heartbeat, or heartbeats back): ask for all
            self._up, self._rounds = True, 0
            self._ask(list(self.wants), now_ns, out)
            return out, events
        if self._asked_ns is not None and now_ns - self._asked_ns < self.check_ns:
            return out, events
        short = self.short(rates)
        if not short:
            self._rounds = 0
            return out, events
        self._rounds += 1
        self.fallback = True  # ignored once: the firmware may know only the old request
        if not self._announced:
            self._announced = True
            events.append(
                LinkEvent(
                    "info",
                    "streams_short",
                    "asked again for "
                    + ", ".join(
                        f"{w.name} ({rates.get(w.name, 0.0):.0f}/{w.hz:g} Hz)" for w in short
                    ),
                    {"rates": {w.name: rates.get(w.name, 0.0) for w in short}},
                )
            )
        self._ask(short, now_ns, out)
        return out, events

    def _ask(
        self, wants: list[StreamWant], now_ns: int, out: list[IntervalRequest | DataStreamRequest]
    ) -> None:
        for w in wants:
            out.append(IntervalRequest(w.msg_id, round(1e6 / w.hz)))
        if self.fallback:
            streams: dict[int, float] = {}
            for w in wants:
                if w.stream is not None:
                    streams[w.stream] = max(streams.get(w.stream, 0.0), w.hz)
            # ArduPilot caps a stream group at 50 Hz; SET_MESSAGE_INTERVAL goes higher.
            out += [DataStreamRequest(s, min(round(hz), 50)) for s, hz in sorted(streams.items())]
        self._asked_ns = now_ns

    def fix(self, want: StreamWant) -> str:
        """What the operator can set when the vehicle does not send ``want``."""
        if self.kind == "ardupilot" and want.ardupilot_group:
            hz = min(round(want.hz), 50)
            return (
                f"set MAV1_{want.ardupilot_group} = {hz} (ArduPilot 4.7+) or "
                f"SR0_{want.ardupilot_group} = {hz} (4.6 and older) for this link"
            )
        if self.kind == "px4":
            return (
                f"add 'mavlink stream -r {round(want.hz)} -s {want.name}' for this link "
                "to etc/extras.txt"
            )
        return f"enable {want.name} at {want.hz:g} Hz on this link"

    def arm_shortfall(self, rates: Mapping[str, float], *, pose: bool) -> str | None:
        """Why arming must wait for the streams, in one line, or None when they are enough."""
        if not pose:
            return None
        for names in POSE_SETS:
            if all(rates.get(n, 0.0) >= POSE_MIN_HZ for n in names):
                return None
        asked = [w for w in self.wants if any(w.name in s for s in POSE_SETS)]
        lacking = [w for w in asked if rates.get(w.name, 0.0) < POSE_MIN_HZ] or asked
        if not lacking:
            return "no pose message is asked for"
        w = lacking[0]
        how = "SET_MESSAGE_INTERVAL" + (" and REQUEST_DATA_STREAM" if self.fallback else "")
        return (
            f"{w.name} arrives at {rates.get(w.name, 0.0):.1f} Hz, needs >= {POSE_MIN_HZ:g} Hz "
            f"(asked for {w.hz:g} Hz with {how}); {self.fix(w)}"
        )

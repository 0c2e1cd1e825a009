"""QGroundControl (or MAVProxy) alongside: the vehicle's messages relayed to other ground
stations, and what they send back filtered while the controller flies.

``--mavlink-forward URL`` (repeatable) opens one pymavlink connection per URL. Every message
the vehicle sends (its system id; all types, read by the controller or not) is written to
each, as the vehicle framed it, at the rate it arrives. What a ground station sends is
parsed and judged by :func:`decide`: while the controller is in control of the vehicle
(arming, armed, or flying it in its attitude mode) only read-only parameter reads, a
disarm or flight termination (QGC's kill switch) and the user's allow-list reach the
vehicle; otherwise everything does, except requests for message rates (those of the link
the controller reads: a ground station asking for ATTITUDE at 4 Hz would starve the pose).
Every command (COMMAND_LONG/INT, SET_MODE, PARAM_SET) is an event with its origin and the
verdict.

All of it runs on the forwarder's own thread, and only between the loop's ticks (from
1.5 ms after a tick's setpoint went out to 0.4 ms before the next:
:meth:`~gcs.vehicles.mavlink.MavlinkLink._wait_between_ticks`, checked before each frame,
so that a pass the OS delayed stops short of the next tick), so that it takes the GIL
from neither a tick's send nor the rest of its work; the loop thread only drains the event
deque it already drains.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import logging
import os
import select
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from gcs.vehicles import _mav
from gcs.vehicles._events import LinkEvent

__all__ = [
    "FORWARD_SCHEMES",
    "ForwardVerdict",
    "MavlinkForwarder",
    "check_allow",
    "check_forward_url",
    "decide",
]

_log = logging.getLogger(__name__)

FORWARD_SCHEMES = ("udpout:", "udpin:", "tcp:", "tcpin:")
READ_ONLY = frozenset({"PARAM_REQUEST_READ", "PARAM_REQUEST_LIST"})
COMMANDS = frozenset({"COMMAND_LONG", "COMMAND_INT", "SET_MODE", "PARAM_SET"})
MAV_CMD_DO_FLIGHTTERMINATION = 185
QUEUE_MAX = 4096  # vehicle frames waiting for the forwarder; beyond, the oldest go
EVENTS_PER_S = 10  # command events a second at most; the rest are counted
READ_PER_PASS = 64  # messages read from one ground station per pass


@dataclasses.dataclass(frozen=True)
class ForwardVerdict:
    """What happens to one message from a ground station.

    Attributes:
        passes: Whether it goes on to the vehicle.
        reason: Why, in a few words.
    """

    passes: bool
    reason: str


def decide(
    kind: str,
    *,
    command: int | None = None,
    param1: float = 0.0,
    in_control: bool,
    allow: frozenset[str] = frozenset(),
    command_name: str = "",
) -> ForwardVerdict:
    """Whether a message from another ground station may reach the vehicle.

    Args:
        kind: Its MAVLink type (``COMMAND_LONG``, ``PARAM_REQUEST_READ`` …).
        command: MAV_CMD of a COMMAND_LONG/INT.
        param1: Its param1 (0 on ARM_DISARM is a disarm; 1 on FLIGHTTERMINATION, a kill).
        in_control: Whether the controller is flying the vehicle now.
        allow: Message types or MAV_CMD names the user lets through.
        command_name: The MAV_CMD's name (``MAV_CMD_DO_SET_MODE``), for ``allow``.
    """
    if command is not None:
        if command == _mav.MAV_CMD_COMPONENT_ARM_DISARM and param1 < 0.5:
            return ForwardVerdict(True, "disarm")
        if command == MAV_CMD_DO_FLIGHTTERMINATION and param1 >= 0.5:
            return ForwardVerdict(True, "flight termination")
        if command == _mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            return ForwardVerdict(False, "message rates are the controller's")
    if kind == "REQUEST_DATA_STREAM":
        return ForwardVerdict(False, "message rates are the controller's")
    if kind in READ_ONLY:
        return ForwardVerdict(True, "read-only")
    if kind in allow or (command_name and command_name in allow):
        return ForwardVerdict(True, "allowed")
    if in_control:
        return ForwardVerdict(False, "the controller is in control")
    return ForwardVerdict(True, "the controller is not in control")


def check_forward_url(url: str) -> None:
    """Raises ``ValueError`` (one line) unless ``url`` is a link a ground station uses."""
    if not url.startswith(FORWARD_SCHEMES):
        raise ValueError(
            f"--mavlink-forward {url!r}: must be udpout:HOST:PORT (QGC listens on 14550), "
            "udpin:HOST:PORT, tcp:HOST:PORT or tcpin:HOST:PORT"
        )
    parts = url.split(":", 1)[1].rsplit(":", 1)
    if len(parts) != 2 or not parts[1].isdigit() or not 1 <= int(parts[1]) <= 65535:
        raise ValueError(f"--mavlink-forward {url!r}: the port must be a number in [1, 65535]")


def check_allow(names: Sequence[str]) -> frozenset[str]:
    """The allow-list, each name a MAVLink message type or a MAV_CMD name.

    Raises:
        ValueError: One line naming the first unknown name.
    """
    mavlink = _mav.mavutil().mavlink
    messages = {cls.msgname for cls in mavlink.mavlink_map.values()}
    commands = {e.name for e in mavlink.enums["MAV_CMD"].values()}
    for name in names:
        if name not in messages and name not in commands:
            raise ValueError(
                f"--mavlink-forward-allow {name!r}: not a MAVLink message type "
                "(PARAM_SET) or command (MAV_CMD_DO_SET_MODE)"
            )
    return frozenset(names)


class MavlinkForwarder:
    """Relays the vehicle to other ground stations, and their traffic back through a filter.

    Args:
        urls: One pymavlink URL per ground station.
        to_vehicle: Writes a frame to the vehicle (the link's connection).
        in_control: Whether the controller flies the vehicle now (any thread).
        events: Where command events go (the link's deque, drained by the loop).
        allow: Message types or MAV_CMD names that always pass.
        before_tick: Returns when the loop is between ticks (the link's guard).
        system_id: Our system id (the connections' own, for pymavlink).
    """

    def __init__(
        self,
        urls: Sequence[str],
        *,
        to_vehicle: Callable[[bytes], None],
        in_control: Callable[[], bool],
        events: collections.deque[LinkEvent],
        allow: frozenset[str] = frozenset(),
        before_tick: Callable[[], None] = lambda: None,
        system_id: int = 255,
    ) -> None:
        mavutil = _mav.mavutil()
        self._mavlink = mavutil.mavlink
        self.urls = tuple(urls)
        self.allow = allow
        self._to_vehicle = to_vehicle
        self._in_control = in_control
        self._events = events
        self._before_tick = before_tick
        self._counts: collections.Counter[str] = collections.Counter()
        self._counts_lock = threading.Lock()
        self._queue: collections.deque[bytes] = collections.deque(maxlen=QUEUE_MAX)
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        self._stop = threading.Event()
        self._event_window = (0, 0)  # (second, events in it)
        # True: the vehicle's frames are not relayed (a benchmark's baseline).
        self.paused = False
        # A benchmark's trace: (start, end) wall ns of each pass that did work.
        self.passes: collections.deque[tuple[int, int]] | None = None
        self.enqueue_ns = 0  # with a trace: the receiver thread's time in from_vehicle
        self._segment = 0
        # False: the guard only before each pass (a benchmark's alternative).
        self.frame_guard = True
        self.conns: list[Any] = []
        try:
            for url in self.urls:
                conn = mavutil.mavlink_connection(
                    url, source_system=system_id, dialect=_mav.DIALECT, autoreconnect=False
                )
                conn.mav.robust_parsing = True
                self.conns.append(conn)
        except Exception as exc:
            self.close()
            raise ValueError(f"--mavlink-forward: cannot open ({exc})") from None
        self._thread = threading.Thread(target=self._run, name="gcs-mavlink-fwd", daemon=True)
        self._thread.start()

    def _count(self, what: str) -> None:
        with self._counts_lock:
            self._counts[what] += 1

    @property
    def counts(self) -> dict[str, int]:
        """Frames relayed each way, dropped, and errors (a copy; any thread)."""
        with self._counts_lock:
            return dict(self._counts)

    # ---- receiver thread -----------------------------------------------------------
    def from_vehicle(self, frame: bytes) -> None:
        """Queues one of the vehicle's frames for the ground stations (cheap: no I/O)."""
        if self.paused:
            return
        t0 = time.perf_counter_ns() if self.passes is not None else 0
        was_empty = not self._queue
        if len(self._queue) == QUEUE_MAX:
            self._count("queue_dropped")
        self._queue.append(frame)
        if was_empty:
            with contextlib.suppress(OSError):  # full pipe: a wake-up is pending anyway
                os.write(self._wake_w, b"x")
        if t0:
            self.enqueue_ns += time.perf_counter_ns() - t0

    # ---- forwarder thread ------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            fds = [self._wake_r] + [f for f in (self._fd(c) for c in self.conns) if f is not None]
            try:
                select.select(fds, [], [], 0.05)
            except (OSError, ValueError):
                if self._stop.is_set():
                    return
                time.sleep(0.05)
            with contextlib.suppress(OSError):
                os.read(self._wake_r, 4096)
            if self._stop.is_set():
                return
            self._before_tick()
            t0 = time.thread_time_ns()
            self._segment = time.time_ns()
            try:
                self._relay_out()
                for url, conn in zip(self.urls, self.conns, strict=True):
                    self._read(url, conn)
            except Exception:
                _log.debug("mavlink forward failed", exc_info=True)
                self._count("errors")
                time.sleep(0.05)
            with self._counts_lock:  # this thread's own CPU, the forward's whole cost
                self._counts["busy_us"] += (time.thread_time_ns() - t0) // 1000
            if self.passes is not None:
                self.passes.append((self._segment, time.time_ns()))

    def _guard(self) -> None:
        """Between two frames of a pass: waits (GIL released) if the next tick is near, so
        that a pass the OS delayed does not run on into a tick and take the GIL from it."""
        if not self.frame_guard:
            return
        before = time.time_ns()
        self._before_tick()
        if self.passes is not None:
            after = time.time_ns()
            if after - before > 20_000:  # it waited: the work before and after are apart
                self.passes.append((self._segment, before))
                self._segment = after

    @staticmethod
    def _fd(conn: Any) -> int | None:
        port = getattr(conn, "port", None)
        try:
            return int(port.fileno()) if port is not None else getattr(conn, "fd", None)
        except OSError:
            return None

    def _relay_out(self) -> None:
        q = self._queue
        for _ in range(len(q)):
            self._guard()
            frame = q.popleft()
            for conn in self.conns:
                try:
                    conn.write(frame)
                    self._count("to_gcs")
                except OSError:  # nobody listens there yet (ECONNREFUSED)
                    self._count("to_gcs_errors")

    def _read(self, url: str, conn: Any) -> None:
        for _ in range(READ_PER_PASS):
            self._guard()
            try:
                msg = conn.recv_msg()
            except Exception:
                self._count("bad_data")
                return
            if msg is None:
                return
            kind = msg.get_type()
            if kind == "BAD_DATA" or kind.startswith("UNKNOWN_"):
                self._count("bad_data")
                continue
            self._judge(url, msg, kind)

    def _judge(self, url: str, msg: Any, kind: str) -> None:
        command = int(msg.command) if kind in ("COMMAND_LONG", "COMMAND_INT") else None
        param1 = float(msg.param1) if command is not None else 0.0
        name = ""
        if command is not None:
            entry = self._mavlink.enums["MAV_CMD"].get(command)
            name = entry.name if entry is not None else f"MAV_CMD {command}"
        in_control = self._in_control()
        verdict = decide(
            kind,
            command=command,
            param1=param1,
            in_control=in_control,
            allow=self.allow,
            command_name=name,
        )
        if verdict.passes:
            self._to_vehicle(msg.get_msgbuf())
            self._count("to_vehicle")
        else:
            self._count("dropped")
        if kind in COMMANDS:
            self._command_event(url, msg, kind, name, verdict)

    def _command_event(
        self, url: str, msg: Any, kind: str, name: str, verdict: ForwardVerdict
    ) -> None:
        second = time.monotonic_ns() // 1_000_000_000
        start, n = self._event_window
        if second != start:
            start, n = second, 0
        self._event_window = (start, n + 1)
        if n >= EVENTS_PER_S:
            self._count("events_dropped")
            return
        what = name or kind
        if kind == "PARAM_SET":
            what = f"PARAM_SET {msg.param_id}"
        elif kind == "SET_MODE":
            what = f"SET_MODE {msg.custom_mode}"
        elif kind == "COMMAND_LONG" or kind == "COMMAND_INT":
            what = f"{name} ({msg.param1:g}, {msg.param2:g})"
        origin = f"{url} system {msg.get_srcSystem()} component {msg.get_srcComponent()}"
        verb = "forwarded" if verdict.passes else "dropped"
        self._events.append(
            LinkEvent(
                "info",
                f"mavlink_{verb}",
                f"{what} from {origin}: {verb} ({verdict.reason})",
                {
                    "origin": url,
                    "system": msg.get_srcSystem(),
                    "component": msg.get_srcComponent(),
                    "message": kind,
                    "command": name or None,
                    "passed": verdict.passes,
                    "reason": verdict.reason,
                },
            )
        )

    def close(self) -> None:
        """Stops the thread and closes the connections."""
        self._stop.set()
        with contextlib.suppress(OSError):
            os.write(self._wake_w, b"x")
        thread = getattr(self, "_thread", None)
        if thread is not None:
            thread.join(timeout=1.0)
        for conn in self.conns:
            with contextlib.suppress(Exception):
                conn.close()
        for fd in (self._wake_r, self._wake_w):
            with contextlib.suppress(OSError):
                os.close(fd)

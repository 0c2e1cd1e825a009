"""``gcs replay``: a recorded flight published on Zenoh as if a controller flew it.

The replay holds the liveliness token ``gcs/ID/alive`` of its own vehicle id (by default
``replay-<recorded id>``) and puts the recorded telemetry, status and events on that
vehicle's keys, paced by their recorded timestamps (divided by the speed). Messages keep
their recorded ``stamp_ns`` and ``t``; only ``vehicle`` is the replay's, and the status
says ``plant: "replay"``. The queryable ``gcs/ID/replay`` takes pause, resume, seek and
speed (:class:`~gcs.bus.messages.ReplayRequest`); commands on ``gcs/ID/cmd/*`` are refused
with a reply, and ``gcs/ID/config`` answers with the recorded configuration.
"""

from __future__ import annotations

import bisect
import contextlib
import json
import signal
import threading
import time
from typing import Any, Final

import msgspec

from gcs.bus import keys
from gcs.bus.messages import (
    BadRequest,
    Event,
    Status,
    Telemetry,
    decode_replay_request,
    encode,
    encode_reply,
)
from gcs.logs._reader import FlightLog
from gcs.logs._schemas import EVENTS, STATUS, TELEMETRY

__all__ = ["Replay", "ReplayError", "run_replay"]

STATUS_REPEAT_S: Final = 0.5  # while paused, the last status again at this period
_KINDS: Final[dict[str, type[msgspec.Struct]]] = {
    TELEMETRY: Telemetry,
    STATUS: Status,
    EVENTS: Event,
}


class ReplayError(ValueError):
    """A log that cannot be replayed (one line)."""


class _Item(msgspec.Struct, frozen=True, gc=False):
    kind: str
    t: float
    stamp_ns: int
    payload: bytes


class Replay:
    """The playback of one log: a position, a speed, paused or not (thread-safe).

    Args:
        log: The flight log.
        vehicle: The id to publish under.
        speed: Playback speed, 0.05 to 50.
        paused: Start paused.

    Raises:
        ReplayError: If the log holds no telemetry.
    """

    def __init__(
        self, log: FlightLog, *, vehicle: str, speed: float = 1.0, paused: bool = False
    ) -> None:
        keys.check_vehicle_id(vehicle)
        if not 0.05 <= speed <= 50.0:
            raise ReplayError(f"replay: speed must be in [0.05, 50], got {speed:g}")
        self.log = log
        self.vehicle = vehicle
        self.items = _items(log, vehicle)
        if not any(i.kind == TELEMETRY for i in self.items):
            raise ReplayError(f"{log.path}: no telemetry to replay")
        self.stamps = [i.stamp_ns for i in self.items]
        self.times = _monotonic([i.t for i in self.items])
        self.t_start = self.items[0].t
        self.t_end = max(i.t for i in self.items)
        self._lock = threading.Lock()
        self.wake = threading.Event()
        self._speed = speed
        self._paused = paused
        self._index = 0
        self._anchor_wall = time.monotonic_ns()
        self._anchor_stamp = self.items[0].stamp_ns
        self._resend_status = False

    # ---- control (any thread) --------------------------------------------------------
    def info(self) -> dict[str, Any]:
        """The playback's state, as the replay queryable replies it."""
        with self._lock:
            return self._info()

    def _info(self) -> dict[str, Any]:
        i = min(self._index, len(self.items) - 1)
        return {
            "vehicle": self.vehicle,
            "recorded_vehicle": self.log.vehicle,
            "file": self.log.path.name,
            "paused": self._paused,
            "speed": self._speed,
            "t": self.items[i].t,
            "t_start": self.t_start,
            "t_end": self.t_end,
            "at_end": self._index >= len(self.items),
        }

    def control(
        self, action: str, *, t: float | None = None, speed: float | None = None
    ) -> dict[str, Any]:
        """Applies pause, resume, seek (to recorded controller time ``t``, s), speed or
        info; returns :meth:`info`."""
        with self._lock:
            now = time.monotonic_ns()
            if action == "pause":
                self._index = self._next_due(now)
                self._paused = True
            elif action == "resume":
                if self._index >= len(self.items):
                    self._index = 0  # resume at the end starts over
                self._paused = False
                self._anchor(now)
            elif action == "seek":
                assert t is not None
                target = min(max(t, self.t_start), self.t_end)
                self._index = bisect.bisect_left(self.times, target)
                self._anchor(now)
                self._resend_status = True
            elif action == "speed":
                assert speed is not None
                self._index = self._next_due(now)
                self._speed = speed
                self._anchor(now)
            info = self._info()
        self.wake.set()
        return info

    def _anchor(self, now: int) -> None:
        i = min(self._index, len(self.items) - 1)
        self._anchor_wall = now
        self._anchor_stamp = self.items[i].stamp_ns

    def _next_due(self, now: int) -> int:
        """Index of the first item not yet due at ``now`` (lock held)."""
        if self._paused:
            return self._index
        limit = self._anchor_stamp + (now - self._anchor_wall) * self._speed
        i = self._index
        while i < len(self.items) and self.items[i].stamp_ns <= limit:
            i += 1
        return i

    # ---- playing (the replay's own thread) -------------------------------------------
    def due(self, now: int) -> tuple[list[_Item], float]:
        """The items due at monotonic ``now`` (ns), and how long to sleep after, s."""
        with self._lock:
            out: list[_Item] = []
            if self._resend_status:
                self._resend_status = False
                last = self._last_status(self._index)
                if last is not None:
                    out.append(last)
            if self._paused or self._index >= len(self.items):
                return out, STATUS_REPEAT_S
            end = self._next_due(now)
            out += self.items[self._index : end]
            self._index = end
            if end >= len(self.items):
                return out, STATUS_REPEAT_S
            wait_ns = (self.items[end].stamp_ns - self._anchor_stamp) / self._speed - (
                now - self._anchor_wall
            )
            return out, min(max(wait_ns / 1e9, 0.0), 0.05)

    def last_status(self) -> _Item | None:
        with self._lock:
            return self._last_status(self._index)

    def _last_status(self, index: int) -> _Item | None:
        for i in range(min(index, len(self.items)) - 1, -1, -1):
            if self.items[i].kind == STATUS:
                return self.items[i]
        return next((i for i in self.items if i.kind == STATUS), None)

    @property
    def finished(self) -> bool:
        with self._lock:
            return self._index >= len(self.items) and not self._paused


def _monotonic(values: list[float]) -> list[float]:
    out: list[float] = []
    top = -float("inf")
    for v in values:
        top = max(top, v)
        out.append(top)
    return out


def _items(log: FlightLog, vehicle: str) -> list[_Item]:
    items: list[_Item] = []
    decoders = {k: msgspec.json.Decoder(cls) for k, cls in _KINDS.items()}
    for m in log.messages:
        dec = decoders.get(m.topic)
        if dec is None:
            continue
        try:
            msg = dec.decode(m.data)
        except (msgspec.DecodeError, msgspec.ValidationError):
            continue
        if isinstance(msg, Status):
            msg = msgspec.structs.replace(msg, vehicle=vehicle, plant="replay")
        else:
            msg = msgspec.structs.replace(msg, vehicle=vehicle)
        assert isinstance(msg, Telemetry | Status | Event)
        items.append(_Item(m.topic, msg.t, msg.stamp_ns, encode(msg)))
    return items


def run_replay(
    replay: Replay, session: Any, *, once: bool = False, stop: threading.Event | None = None
) -> None:
    """Plays ``replay`` on ``session`` until the end (``once``), ``stop``, or a signal."""
    stop = stop or threading.Event()
    v = replay.vehicle
    config = dict(replay.log.config, vehicle=v, replay={"file": replay.log.path.name})
    config_bytes = json.dumps(config).encode()

    def on_replay(query: Any) -> None:
        payload = query.payload.to_bytes() if query.payload is not None else b""
        try:
            req = decode_replay_request(payload)
        except BadRequest as exc:
            reply = encode_reply(ok=False, error=str(exc).splitlines()[0])
        else:
            reply = encode_reply(ok=True, **replay.control(req.action, t=req.t, speed=req.speed))
        query.reply(query.key_expr, reply)

    def on_cmd(query: Any) -> None:
        try:
            name = keys.command_of(query.key_expr)
        except ValueError:
            name = "command"
        error = f"{name}: vehicle {v} is a replay of a recorded flight; it takes no commands"
        query.reply(query.key_expr, encode_reply(ok=False, error=error))

    def on_config(query: Any) -> None:
        query.reply(query.key_expr, config_bytes)

    pubs = {
        TELEMETRY: session.declare_publisher(keys.telemetry(v)),
        STATUS: session.declare_publisher(keys.status(v)),
        EVENTS: session.declare_publisher(keys.events(v)),
    }
    entities: list[Any] = list(pubs.values())
    entities.append(session.declare_queryable(keys.replay(v), on_replay))
    entities.append(session.declare_queryable(keys.cmd_all(v), on_cmd))
    entities.append(session.declare_queryable(keys.config(v), on_config))
    entities.append(session.liveliness().declare_token(keys.alive(v)))
    previous: dict[signal.Signals, Any] = {}

    def on_signal(signum: int, frame: Any) -> None:
        stop.set()
        replay.wake.set()

    if threading.current_thread() is threading.main_thread():
        for s in (signal.SIGINT, signal.SIGTERM):
            previous[s] = signal.signal(s, on_signal)
    try:
        last_status_put = time.monotonic()
        while not stop.is_set():
            items, sleep_s = replay.due(time.monotonic_ns())
            for item in items:
                pubs[item.kind].put(item.payload)
                if item.kind == STATUS:
                    last_status_put = time.monotonic()
            if once and replay.finished:
                break
            if time.monotonic() - last_status_put >= STATUS_REPEAT_S:
                status = replay.last_status()  # paused: the UI still sees the vehicle
                if status is not None:
                    pubs[STATUS].put(status.payload)
                last_status_put = time.monotonic()
            replay.wake.wait(sleep_s)
            replay.wake.clear()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        for entity in reversed(entities):
            with contextlib.suppress(Exception):  # a closed session: nothing to undeclare
                entity.undeclare()

"""The UI's side of the Zenoh interface: finds vehicles, collects what they publish, sends
commands and operator heartbeats.

Zenoh calls back on its own threads. Each callback only decodes and stores (a ring append,
a slot write); the render thread reads. Commands are queries answered by the controller;
a query blocks only the thread that asked (a viser callback worker), never the bus.
"""

from __future__ import annotations

import bisect
import collections
import json
import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import zenoh

from gcs.bus import keys
from gcs.bus.history import declare_event_subscriber
from gcs.bus.messages import (
    BadMessage,
    Event,
    Heartbeat,
    Reply,
    Status,
    Telemetry,
    decode_config,
    decode_event,
    decode_reply,
    decode_status,
    decode_telemetry,
    encode,
    encode_request,
)
from gcs.ui._buffer import COLUMNS, MODE_CODES, TelemetryRing

__all__ = ["BusClient", "VehicleFeed"]

_log = logging.getLogger(__name__)
COMMAND_TIMEOUT_S = 3.0
HEARTBEAT_HZ = 5.0
CONFIG_RETRY_S = 2.0
EVENTS_KEPT = 200


class VehicleFeed:
    """Everything the UI knows about one vehicle (written by bus threads).

    Attributes:
        vehicle: Its id.
        alive: Whether its liveliness token is present.
        ring: Its recent telemetry rows.
        status: The last status, or None.
        config: Its configuration (the ``config`` queryable), or None until fetched.
        events: The last events, oldest first.
        bad_messages: Messages that did not decode (counted, never raised).
    """

    def __init__(self, vehicle: str) -> None:
        self.vehicle = vehicle
        self.alive = True
        self.lost_at: float | None = None
        self.ring = TelemetryRing()
        self.status: Status | None = None
        self.status_rx_mono: float | None = None
        self.telemetry_rx_mono: float | None = None
        self.last_telemetry: Telemetry | None = None
        self.config: dict[str, Any] | None = None
        self.config_asked_mono: float | None = None
        self.events: collections.deque[Event] = collections.deque(maxlen=EVENTS_KEPT)
        self.events_seen = 0
        self.bad_messages = 0
        self._row = np.zeros(len(COLUMNS))

    def add_event(self, event: Event) -> None:
        """Keeps ``events`` oldest first: one recovered after a dropped link (docs/
        protocol.md, "Events a subscriber missed") arrives after newer ones and goes where
        it happened."""
        events = self.events
        if not events or event.stamp_ns >= events[-1].stamp_ns:
            events.append(event)
        else:
            if len(events) == events.maxlen:
                events.popleft()
            i = bisect.bisect_right([e.stamp_ns for e in events], event.stamp_ns)
            events.insert(i, event)
        self.events_seen += 1

    def add_telemetry(self, tel: Telemetry) -> None:
        r = self._row
        r[0] = tel.t
        r[1:4] = tel.state.pos
        r[4:7] = tel.ref.pos
        r[7:10] = tel.state.rpy
        r[10] = tel.ref.yaw
        r[11:15] = tel.s
        r[15] = tel.cmd.roll
        r[16] = tel.cmd.pitch
        r[17] = tel.cmd.thrust_n
        r[18] = tel.gains_rev
        r[19] = tel.seq
        r[20] = MODE_CODES.get(tel.flight_state, 0.0)
        if tel.seq == 0 or (self.last_telemetry is not None and tel.t < self.last_telemetry.t):
            self.ring.clear()  # the controller restarted: its clock began again
        self.ring.append(r)
        self.last_telemetry = tel
        self.telemetry_rx_mono = time.monotonic()


class BusClient:
    """Subscribes to every vehicle on the bus.

    Args:
        session: An open Zenoh session (the caller closes it, after :meth:`close`).
        operator: The name this UI signs commands and heartbeats with.
        on_change: Called (no arguments, on a bus thread) when a vehicle appears, is
            lost, or sends a status or an event: the UI refreshes its panels.
    """

    def __init__(
        self,
        session: zenoh.Session,
        *,
        operator: str,
        on_change: Callable[[], None] | None = None,
    ) -> None:
        self.session = session
        self.operator = operator
        self.on_change = on_change or (lambda: None)
        self.vehicles: dict[str, VehicleFeed] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._entities: list[Any] = [
            session.declare_subscriber(keys.TELEMETRY_ANY, self._on_telemetry),
            session.declare_subscriber(keys.STATUS_ANY, self._on_status),
            declare_event_subscriber(session, keys.EVENTS_ANY, self._on_event),
            session.liveliness().declare_subscriber(keys.ALIVE_ANY, self._on_alive, history=True),
        ]
        self._heartbeat = threading.Thread(
            target=self._heartbeats, name="gcs-ui-heartbeat", daemon=True
        )
        self._heartbeat.start()

    def close(self) -> None:
        self._stop.set()
        self._heartbeat.join(timeout=2.0)
        for entity in reversed(self._entities):
            try:
                entity.undeclare()
            except Exception:  # the session may already be closed
                _log.debug("undeclare failed", exc_info=True)
        self._entities.clear()

    # ---- bus callbacks (Zenoh threads) -----------------------------------------------
    def _feed(self, key: Any) -> VehicleFeed | None:
        try:
            vehicle = keys.vehicle_of(str(key))
        except ValueError:
            return None
        with self._lock:
            feed = self.vehicles.get(vehicle)
            if feed is None:
                feed = self.vehicles[vehicle] = VehicleFeed(vehicle)
                threading.Thread(target=self.fetch_config, args=(vehicle,), daemon=True).start()
        return feed

    def _on_alive(self, sample: Any) -> None:
        feed = self._feed(sample.key_expr)
        if feed is None:
            return
        if sample.kind == zenoh.SampleKind.PUT:
            if not feed.alive:
                threading.Thread(
                    target=self.fetch_config, args=(feed.vehicle,), daemon=True
                ).start()
            feed.alive, feed.lost_at = True, None
        else:
            feed.alive, feed.lost_at = False, time.monotonic()
        self.on_change()

    def _on_telemetry(self, sample: Any) -> None:
        feed = self._feed(sample.key_expr)
        if feed is None:
            return
        try:
            feed.add_telemetry(decode_telemetry(sample.payload.to_bytes()))
        except BadMessage:
            feed.bad_messages += 1

    def _on_status(self, sample: Any) -> None:
        feed = self._feed(sample.key_expr)
        if feed is None:
            return
        try:
            feed.status = decode_status(sample.payload.to_bytes())
        except BadMessage:
            feed.bad_messages += 1
            return
        feed.status_rx_mono = time.monotonic()
        feed.alive = True
        self.on_change()

    def _on_event(self, sample: Any) -> None:
        feed = self._feed(sample.key_expr)
        if feed is None:
            return
        try:
            event = decode_event(sample.payload.to_bytes())
        except BadMessage:
            feed.bad_messages += 1
            return
        feed.add_event(event)
        self.on_change()

    def _heartbeats(self) -> None:
        # Operator presence: the controller may hold or land a vehicle whose operator
        # went quiet, so the UI says it is here as long as it runs.
        while not self._stop.wait(1.0 / HEARTBEAT_HZ):
            with self._lock:
                alive = [v for v, f in self.vehicles.items() if f.alive]
                now = time.monotonic()
                # A config asked for while the controller was still starting (its
                # queryable not yet declared, or its reply lost) is asked for again: the
                # panels that need it (limits, the predictor's law) wait on it.
                unconfigured = [
                    v
                    for v, f in self.vehicles.items()
                    if f.alive
                    and f.config is None
                    and (f.config_asked_mono is None or now - f.config_asked_mono >= CONFIG_RETRY_S)
                ]
                for vehicle in unconfigured:
                    self.vehicles[vehicle].config_asked_mono = now
            for vehicle in unconfigured:
                threading.Thread(target=self.fetch_config, args=(vehicle,), daemon=True).start()
            for vehicle in alive:
                beat = Heartbeat(operator=self.operator, stamp_ns=time.time_ns())
                try:
                    self.session.put(keys.heartbeat(vehicle), encode(beat))
                except Exception:  # a closing session: the next beat or close() ends it
                    _log.debug("heartbeat failed", exc_info=True)

    # ---- requests (any thread but a Zenoh callback) -----------------------------------
    def command(
        self,
        vehicle: str,
        name: str,
        body: dict[str, Any] | None = None,
        *,
        timeout: float = COMMAND_TIMEOUT_S,
    ) -> Reply:
        """Sends one command and returns the controller's reply (or why there was none)."""
        return self._request(keys.cmd(vehicle, name), name, vehicle, body, timeout)

    def replay(self, vehicle: str, body: dict[str, Any]) -> Reply:
        """Sends a playback request (pause, resume, seek, speed, info) to a ``gcs replay``."""
        return self._request(keys.replay(vehicle), "replay", vehicle, body, COMMAND_TIMEOUT_S)

    def _request(
        self, key: str, what: str, vehicle: str, body: dict[str, Any] | None, timeout: float
    ) -> Reply:
        """One query signed by this operator; its reply, or a reply that says why not."""
        try:  # the request struct, checked here as the controller will check it
            data = encode_request(what, body, requester=self.operator)
        except BadMessage as exc:
            return Reply(ok=False, error=str(exc))
        try:
            replies = list(self.session.get(key, payload=data, timeout=timeout))
        except Exception as exc:
            return Reply(ok=False, error=f"{what}: bus error ({exc})")
        for reply in replies:
            if reply.ok is not None:
                try:
                    return decode_reply(reply.ok.payload)
                except BadMessage as exc:
                    return Reply(ok=False, error=f"{what}: unreadable reply ({exc})")
        err = replies[0].err if replies else None
        if err is not None:
            return Reply(ok=False, error=f"{what}: {err.payload.to_string()}")
        return Reply(
            ok=False, error=f"{what}: no reply from vehicle {vehicle} within {timeout:g} s"
        )

    def fetch_config(self, vehicle: str) -> dict[str, Any] | None:
        """Asks a vehicle for its configuration and keeps it in its feed.

        Asked when a vehicle appears or comes back, and again every ``CONFIG_RETRY_S``
        while it is alive without one.
        """
        with self._lock:
            feed = self.vehicles.get(vehicle)
            if feed is not None:
                feed.config_asked_mono = time.monotonic()
        try:
            replies = list(self.session.get(keys.config(vehicle), timeout=COMMAND_TIMEOUT_S))
        except Exception:
            return None
        for reply in replies:
            if reply.ok is None:
                continue
            raw = reply.ok.payload.to_bytes()
            try:
                decode_config(raw)  # a config that is not one is not kept
                config = json.loads(raw)
            except ValueError:
                continue
            if isinstance(config, dict):
                with self._lock:
                    feed = self.vehicles.get(vehicle)
                if feed is not None:
                    feed.config = config
                    self.on_change()
                return config
        return None

    def feeds(self) -> list[VehicleFeed]:
        with self._lock:
            return list(self.vehicles.values())


def finite(value: float) -> bool:
    return isinstance(value, int | float) and math.isfinite(value)

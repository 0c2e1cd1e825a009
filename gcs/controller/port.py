"""The node's bus port: what it declares on Zenoh, how it answers queries, and what (and how
often) the loop publishes.

Threads. Zenoh calls :meth:`BusPort._on_query`, :meth:`BusPort._on_config` and the heartbeat
subscriber on its own threads. A query for a command with work to do off the loop
(:meth:`gcs.controller.commands.CommandQueue.is_prepared`) is answered on the port's one
worker thread, so a slow build never holds up the queries behind it (an E-STOP among them).
:meth:`BusPort.publish` runs on the loop thread and only hands encoded messages to the
publishing thread (:mod:`gcs.controller._publisher`), so the loop never waits for Zenoh.
"""

from __future__ import annotations

import collections
import logging
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING, Any

import zenoh

from gcs.bus import keys
from gcs.bus.history import declare_event_publisher
from gcs.bus.messages import Event, Payload, encode, encode_reply, encode_telemetry
from gcs.controller._publisher import BackgroundPublisher

if TYPE_CHECKING:
    from gcs.controller.node import ControllerNode

__all__ = ["BusPort", "StatusThrottle"]

_log = logging.getLogger(__name__)
MAX_TRAJECTORY_JOBS = 2  # prepared requests being checked or waiting, at most


class StatusThrottle:
    """When the loop sends a status: every ``every`` ticks, and at once after a change.

    Args:
        every: Ticks between two periodic statuses.
    """

    def __init__(self, every: int) -> None:
        self.every = max(1, every)
        self.dirty = True
        """Something in the status changed: send one at the next tick (loop thread)."""
        self._next_k = 0

    def due(self, k: int) -> bool:
        """Whether tick ``k`` sends a status (then the caller clears :attr:`dirty`)."""
        # By deadline, not k % every: an overrun skips deadlines, and a skipped multiple of
        # `every` would otherwise drop that period's status.
        every = self.every
        if k == 0 or k < self._next_k - every:  # a new run counts k from 0 again
            self._next_k = 0
        if k >= self._next_k:
            self._next_k = (k // every + 1) * every
            return True
        return self.dirty


class BusPort:
    """The node's keys on one Zenoh session.

    Args:
        node: The node it serves.
        session: An open Zenoh session (it stays the caller's to close).
        outbox: The node's events, drained onto the bus by :meth:`publish`.
    """

    def __init__(self, node: ControllerNode, session: Any, outbox: collections.deque[Event]):
        self._node = node
        self._outbox = outbox
        v = node.vehicle
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix=f"gcs-{v}")
        self._jobs_lock = threading.Lock()  # never taken by the loop thread
        self._jobs = 0
        self._publisher = BackgroundPublisher()
        self._pub_telemetry = session.declare_publisher(keys.telemetry(v))
        self._pub_status = session.declare_publisher(keys.status(v))
        # Events are kept and numbered, so a UI that joins late or loses its link (a stall
        # over the 1 s lease) gets back the ones it missed.
        self._pub_events = declare_event_publisher(session, keys.events(v))
        self._entities: list[Any] = [self._pub_telemetry, self._pub_status, self._pub_events]
        self._entities.append(session.declare_queryable(keys.cmd_all(v), self._on_query))
        self._entities.append(session.declare_queryable(keys.config(v), self._on_config))
        self._entities.append(
            session.declare_subscriber(
                keys.heartbeat(v), lambda sample: node.safety.on_heartbeat(sample.payload)
            )
        )
        self._entities.append(session.liveliness().declare_token(keys.alive(v)))
        # One token per process under gcs/ID/alive/ZID: a second controller with this id,
        # met at any time, shows up here as a token with another zenoh id.
        self._zid = str(session.info.zid())
        self._entities.append(
            session.liveliness().declare_subscriber(
                f"{keys.alive(v)}/*", self._on_controller_token, history=True
            )
        )
        self._entities.append(session.liveliness().declare_token(f"{keys.alive(v)}/{self._zid}"))

    def close(self) -> None:
        """Undeclares everything (the session itself belongs to the caller)."""
        self._worker.shutdown(wait=False, cancel_futures=True)
        self._publisher.close()
        for entity in reversed(self._entities):
            try:
                entity.undeclare()
            except Exception:  # an already-closed session: nothing left to undeclare
                _log.debug("undeclare failed", exc_info=True)
        self._entities.clear()

    # ---- the loop's side -----------------------------------------------------------------
    def publish(self, k: int, t: float) -> None:
        """Telemetry every tick, the events raised, and the status when due (loop thread)."""
        node = self._node
        out = self._publisher
        out.put(
            self._pub_telemetry,
            encode_telemetry(
                vehicle=node.vehicle,
                seq=k,
                t=t,
                state=node.estimate,
                ref=node.reference,
                s=node.diag[0:4],
                cmd=node.command,
                flight_state=node.flight.state.value,
                gains_rev=node.gains_rev,
                stamp_ns=node.stamp_ns,
            ),
            droppable=True,
        )
        while self._outbox:
            out.put(self._pub_events, encode(self._outbox.popleft()), droppable=False)
        if node.throttle.due(k):
            status = node.status()
            for observer in node.on_status:
                observer(status)
            out.put(self._pub_status, encode(status), droppable=False)
            node.throttle.dirty = False

    # ---- Zenoh's side --------------------------------------------------------------------
    def _on_controller_token(self, sample: Any) -> None:
        zid = str(sample.key_expr).rsplit("/", 1)[-1]
        if zid != self._zid:
            alive = sample.kind == zenoh.SampleKind.PUT
            self._node.safety.on_peer_token(zid, alive=alive)

    def _on_config(self, query: Any) -> None:
        query.reply(query.key_expr, self._node.config_bytes)

    def _on_query(self, query: Any) -> None:
        try:
            name = keys.command_of(query.key_expr)
        except ValueError as exc:
            query.reply(query.key_expr, encode_reply(ok=False, error=str(exc)))
            return
        # Not copied here: decode_request measures a ZBytes first, so a 32 MB payload past its
        # command's cap is refused by its length, without a 32 MB copy (that glibc keeps).
        payload: Payload = query.payload
        if not self._node.commands.is_prepared(name):
            self._answer(query, name, payload)
            return
        with self._jobs_lock:
            busy = self._jobs >= MAX_TRAJECTORY_JOBS
            if not busy:
                self._jobs += 1
        if busy:
            error = f"{name}: still busy with earlier requests; try again"
            query.reply(query.key_expr, encode_reply(ok=False, error=error))
            query.drop()
            return
        self._worker.submit(self._answer_prepared, query, name, payload)

    def _answer_prepared(self, query: Any, name: str, payload: Payload) -> None:
        try:
            self._answer(query, name, payload)
        finally:
            with self._jobs_lock:
                self._jobs -= 1

    def _answer(self, query: Any, name: str, payload: Payload) -> None:
        try:
            reply = self._node.commands.submit(name, payload)
        except Exception as exc:  # every query gets its one reply, whatever went wrong
            _log.exception("command %s failed", name)
            reply = encode_reply(ok=False, error=f"{name}: internal error ({type(exc).__name__})")
        try:
            query.reply(query.key_expr, reply)
        finally:
            query.drop()

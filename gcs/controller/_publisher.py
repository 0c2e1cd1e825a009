"""Puts the loop's messages on Zenoh from a thread of their own.

A Zenoh ``put`` may wait (congestion control waits up to a millisecond before it drops),
so the 120 Hz loop never calls one: it appends the encoded message to a deque and sets an
event, which costs about a microsecond. Telemetry is droppable (a fresh sample follows in
8 ms); status and events are not, and wait their turn.
"""

from __future__ import annotations

import collections
import logging
import threading
from typing import Any

__all__ = ["BackgroundPublisher"]

_log = logging.getLogger(__name__)


class BackgroundPublisher:
    """A publishing thread fed by the loop.

    Args:
        backlog: Most droppable messages waiting at once; beyond it new ones are dropped
            and counted (the subscriber would rather have the newest than all).
    """

    def __init__(self, *, backlog: int = 240) -> None:
        self._queue: collections.deque[tuple[Any, bytes, bool]] = collections.deque()
        self._pending_droppable = 0
        self._backlog = backlog
        self._ready = threading.Event()
        self._closing = False
        self.dropped = 0
        self._thread = threading.Thread(target=self._run, name="gcs-publisher", daemon=True)
        self._thread.start()

    def put(self, publisher: Any, payload: bytes, *, droppable: bool) -> None:
        """Queues ``payload`` for ``publisher`` (never blocks)."""
        if droppable:
            if self._pending_droppable >= self._backlog:
                self.dropped += 1
                return
            self._pending_droppable += 1
        self._queue.append((publisher, payload, droppable))
        self._ready.set()

    def _run(self) -> None:
        while True:
            self._ready.wait(0.2)
            self._ready.clear()
            while self._queue:
                publisher, payload, droppable = self._queue.popleft()
                if droppable:
                    self._pending_droppable -= 1
                try:
                    publisher.put(payload)
                except Exception:  # a closed session at shutdown; nothing to deliver to
                    _log.debug("put failed", exc_info=True)
            if self._closing:
                return

    def close(self, *, timeout: float = 0.5) -> None:
        """Sends what is queued (for up to ``timeout`` s), then stops the thread."""
        self._closing = True
        self._ready.set()
        self._thread.join(timeout)

"""Events that outlive a dropped link, through Zenoh's advanced publisher and subscriber.

A controller's events (faults, state changes, command outcomes) are few and each matters,
but a plain Zenoh subscriber sees only what arrives while its link is up. The link drops
whenever a process stalls for longer than the 1 s lease (a SIGSTOP, a swapping laptop, a
Wi-Fi gap), and what is published before it comes back is gone. So the controller keeps
its last :data:`EVENT_HISTORY` events in a cache and numbers them, and a subscriber:

- that joins late (a UI opened mid-flight) asks the cache for what it missed;
- that sees a gap in the numbers asks for the missing ones;
- learns from the publisher's heartbeat (at most every :data:`MISS_HEARTBEAT_S`, and only
  after a new event) that the newest event was lost, when no later one would show the gap.

Telemetry and status need none of this: a fresh sample follows within 8 ms or 0.5 s.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import zenoh
import zenoh.ext

__all__ = [
    "EVENT_HISTORY",
    "MISS_HEARTBEAT_S",
    "declare_event_publisher",
    "declare_event_subscriber",
]

EVENT_HISTORY = 200
"""Events a controller keeps for late or reconnecting subscribers (a few kB)."""

MISS_HEARTBEAT_S = 0.5
"""How often a publisher says its newest sequence number, s."""


def declare_event_publisher(session: zenoh.Session, key: str) -> Any:
    """A publisher whose samples a subscriber of :func:`declare_event_subscriber` can
    recover after a gap or a late join.

    Args:
        session: An open session.
        key: The key expression, e.g. ``gcs/qd1/events``.
    """
    return zenoh.ext.declare_advanced_publisher(
        session,
        key,
        cache=zenoh.ext.CacheConfig(max_samples=EVENT_HISTORY),
        # Sporadic: said only when it changed, so a quiet vehicle sends no heartbeats.
        sample_miss_detection=zenoh.ext.MissDetectionConfig(
            heartbeat=None, sporadic_heartbeat=MISS_HEARTBEAT_S
        ),
        publisher_detection=True,
    )


def declare_event_subscriber(
    session: zenoh.Session,
    key: str,
    callback: Callable[[zenoh.Sample], Any],
    *,
    history: int = EVENT_HISTORY,
) -> Any:
    """A subscriber that also gets the publishers' cached samples: on joining, on finding
    a publisher that appears later, and on a gap in a publisher's sequence numbers.

    Samples from a plain publisher (a ``gcs replay``) arrive as from a plain subscriber.

    Args:
        session: An open session.
        key: The key expression, e.g. ``gcs/*/events``.
        callback: Called on a Zenoh thread with each sample, once.
        history: Most cached samples asked of each publisher on joining.
    """
    return zenoh.ext.declare_advanced_subscriber(
        session,
        key,
        callback,
        history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=history),
        recovery=zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True),
        subscriber_detection=True,
    )

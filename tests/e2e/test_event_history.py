"""A controller keeps its recent events for subscribers that join late or lose their link
(``gcs.bus.history``): a UI opened mid-session still shows what happened before it."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from gcs.bus import keys
from gcs.bus.history import EVENT_HISTORY
from gcs.bus.messages import Event, encode
from gcs.bus.session import default_config, free_tcp_port, session_scope
from gcs.ui._bus import BusClient as UiBusClient

from .conftest import BusClient, ControllerProcess


@pytest.mark.slow  # a real-clock controller flown to hover
def test_a_ui_that_joins_late_gets_the_events_it_missed(tmp_path: Path) -> None:
    proc = ControllerProcess("hist1", "--operator-timeout", "0", "--no-log", log_dir=tmp_path)
    bus: BusClient | None = None
    try:
        proc.wait_listening()
        bus = BusClient(proc.endpoint, "hist1")
        bus.wait_alive()
        bus.ok("arm")
        bus.ok("disarm")
        refused = bus.command("gains", {"gains": {"lambda_x": 99.0}})
        assert not refused.ok
        # Enough to fill the cache past its size: the UI gets the newest EVENT_HISTORY.
        for _ in range(EVENT_HISTORY // 2 + 10):
            bus.ok("arm")
            bus.ok("disarm")
        n_sent = 4 * (EVENT_HISTORY // 2 + 11) + 1  # ARMED, arm, DISARMED, disarm each time

        def all_heard() -> bool:
            return len(bus.events) >= n_sent and bus.events[-1].name == "disarm"

        assert bus.wait_for(all_heard, 10.0), len(bus.events)
        published = [(e.name, e.stamp_ns) for e in bus.snapshot_events()]
        with session_scope(default_config(connect=[proc.endpoint])) as session:
            ui = UiBusClient(session, operator="ui-late")
            try:

                def got_history() -> bool:
                    feed = ui.vehicles.get("hist1")
                    return feed is not None and len(feed.events) >= EVENT_HISTORY

                assert bus.wait_for(got_history, 10.0), ui.vehicles
                feed = ui.vehicles["hist1"]
                late = [(e.name, e.stamp_ns) for e in feed.events]
                assert feed.events_seen == EVENT_HISTORY  # each once, no more
                # Then it hears new events as they happen, once each.
                bus.ok("arm")
                assert bus.wait_for(lambda: feed.events_seen == EVENT_HISTORY + 2, 5.0)
                assert [e.name for e in list(feed.events)[-2:]] == ["ARMED", "arm"]
                bus.ok("disarm")
            finally:
                ui.close()
        assert late == published[-EVENT_HISTORY:]
    finally:
        if bus is not None:
            bus.close()
        proc.stop()


def test_an_event_that_arrives_late_is_kept_where_it_happened() -> None:
    """Recovered events come after newer ones; the UI's feed stays oldest first."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with (
        session_scope(default_config(listen=[endpoint])) as controller,
        session_scope(default_config(connect=[endpoint])) as session,
    ):
        ui = UiBusClient(session, operator="ui-order")
        try:
            stamps = [5, 1, 3, 4, 2]  # as a recovery might deliver them, around live ones
            for attempt in range(50):  # the two sessions find each other first
                controller.put(keys.events("ord1"), encode(_event(100 + attempt)))
                time.sleep(0.05)
                if "ord1" in ui.vehicles and ui.vehicles["ord1"].events_seen:
                    break
            feed = ui.vehicles["ord1"]
            seen = feed.events_seen
            for stamp in stamps:
                controller.put(keys.events("ord1"), encode(_event(1000 + stamp)))
            deadline = time.monotonic() + 5.0
            while feed.events_seen < seen + len(stamps) and time.monotonic() < deadline:
                time.sleep(0.01)
            got = [e.stamp_ns for e in feed.events]
        finally:
            ui.close()
    assert got[-5:] == [1001, 1002, 1003, 1004, 1005]
    assert got == sorted(got)


def _event(stamp_ns: int) -> Event:
    return Event(vehicle="ord1", stamp_ns=stamp_ns, t=0.0, kind="info", name="probe")

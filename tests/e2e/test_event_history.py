"""A controller keeps its recent events for subscribers that join late or lose their link
(``gcs.bus.history``): a UI opened mid-session still shows what happened before it."""

from __future__ import annotations

from pathlib import Path

from gcs.bus.history import EVENT_HISTORY
from gcs.bus.session import default_config, session_scope
from gcs.ui._bus import BusClient as UiBusClient

from .conftest import BusClient, ControllerProcess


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

"""The events list of the RMSE tab: time since arming, the clock in a tooltip."""

from __future__ import annotations


def test_events_are_stamped_since_arming_with_the_clock_in_a_tooltip() -> None:
    import datetime

    from gcs.bus.messages import Event
    from gcs.ui.app import events_html

    stamp = 1_700_000_000_000_000_000

    def ev(t: float, kind: str, name: str) -> Event:
        return Event(vehicle="v", stamp_ns=stamp + int(t * 1e9), t=t, kind=kind, name=name)  # type: ignore[arg-type]

    text = events_html([ev(690.0, "info", "started"), ev(700.0, "state", "ARMED"),
                        ev(712.25, "state", "TAKEOFF")])  # fmt: skip
    assert "t=690.0 s" in text  # before any arming: the controller's clock
    assert "T+0.0 s" in text and "T+12.2 s" in text  # 12.25 rounds half to even
    clock = datetime.datetime.fromtimestamp((stamp + 712.25e9) / 1e9).strftime("%H:%M:%S")
    assert f"title='{clock}'" in text
    assert text.index("TAKEOFF") < text.index("started")  # newest first
    assert events_html([]) == ""

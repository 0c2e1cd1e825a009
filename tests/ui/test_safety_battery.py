"""The Safety panel's low-battery line (the pure part: its text from status and events)."""

from __future__ import annotations

import msgspec

from gcs.bus.messages import Event, LoopMsg, RmseMsg, Status
from gcs.ui._bus import VehicleFeed
from gcs.ui.panels import _battery_warning

BASE = Status(
    vehicle="v", stamp_ns=1, t=0.0, armed=False, flight_state="DISARMED", plant="mavlink",
    controller="smc", gains={}, gains_rev=0, rmse_mm=RmseMsg(x=0.0, y=0.0, z=0.0),
    loop=LoopMsg(rate_hz=120.0, jitter_p99_ms=0.0, overruns=0), battery_v=10.35,
    battery_cell_v=3.45,
)  # fmt: skip


def _feed(*events: Event) -> VehicleFeed:
    feed = VehicleFeed("v")
    for e in events:
        feed.add_event(e)
    return feed


def _fault(name: str, limit: float, seq: int) -> Event:
    return Event(
        vehicle="v", stamp_ns=seq, t=0.0, kind="fault", name=name, detail="",
        data={"voltage_v": 10.35, "cell_v": 3.45, "limit_v": limit},
    )  # fmt: skip


def test_nothing_without_a_battery_fault_or_for_the_sim() -> None:
    assert _battery_warning(_feed(), BASE) == ""
    sim = msgspec.structs.replace(BASE, plant="sim", battery_v=None, battery_cell_v=None)
    assert _battery_warning(_feed(), sim) == ""
    assert _battery_warning(None, None) == ""


def test_low_names_the_voltage_and_the_level_crossed_in_amber() -> None:
    st = msgspec.structs.replace(BASE, faults=["battery_low"])
    line = _battery_warning(_feed(_fault("battery_low", 3.5, 1)), st)
    assert "color:#c80" in line and "data-testid='safety-battery'" in line
    assert "⚠ battery low 3.45 < 3.50 V a cell<br>" in line
    assert "10.35 V: no arming; land soon</span>" in line


def test_critical_wins_over_low_in_red_and_says_landing() -> None:
    st = msgspec.structs.replace(
        BASE, battery_cell_v=3.25, faults=["battery_low", "battery_critical"]
    )
    events = (_fault("battery_low", 3.5, 1), _fault("battery_critical", 3.3, 2))
    line = _battery_warning(_feed(*events), st)
    assert "color:#d00" in line and "battery critical 3.25 < 3.30 V a cell<br>" in line
    assert "10.35 V: landing</span>" in line


def test_without_the_faults_event_the_level_is_left_out() -> None:
    st = msgspec.structs.replace(BASE, faults=["battery_low"])
    assert "battery low 3.45 V a cell<br>" in _battery_warning(_feed(), st)

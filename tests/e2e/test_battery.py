"""The low-battery failsafe end to end: ``gcs vehicle-emulator`` drains its pack while armed,
and ``gcs controller`` warns, lands, and then refuses to arm (real processes over UDP)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.e2e.conftest import run_gcs
from tests.e2e.test_mavlink import _flight, _hover, _wait_event

pytestmark = pytest.mark.slow


def test_a_draining_battery_warns_then_lands_and_then_refuses_to_arm(tmp_path: Path) -> None:
    """The emulator's pack drains 0.05 V a cell a second while armed, from 3.62 V: below
    3.5 (battery_low) about 2.4 s after arming, below 3.3 (battery_critical: land) 6.4 s
    after; each counts after 2 s below."""
    emulator = ("--battery-start", "3.62", "--battery-drain", "3.0")
    logs = tmp_path / "flight-logs"
    controller = ("--log-dir", str(logs))
    with _flight(tmp_path, "px4", emulator=emulator, controller=controller) as (vehicle, _):
        bus = vehicle.bus
        st = bus.wait_status(lambda s: s.battery_v is not None, 10.0)
        assert st is not None and st.battery_cell_v == pytest.approx(3.62, abs=0.01)
        n = len(bus.events)
        _hover(bus)
        low = _wait_event(bus, "battery_low", 20.0, since=n)
        assert low.kind == "fault" and low.data["limit_v"] == 3.5
        critical = _wait_event(bus, "battery_critical", 20.0, since=n)
        assert critical.data["cell_v"] < 3.3
        _wait_event(bus, "LANDING", 5.0, since=n)
        names = [e.name for e in list(bus.events)[n:]]
        assert names.index("battery_critical") < names.index("LANDING"), names
        st = bus.wait_state("DISARMED", 30.0)
        assert "battery_critical" in st.faults and st.battery_cell_v is not None
        assert st.battery_cell_v < 3.3
        reply = bus.command("arm")
        assert not reply.ok and "battery" in (reply.error or ""), reply
    # The flight log holds it: gcs logs summary gives the voltage's course and the faults.
    flight = [f for f in sorted(logs.glob("*-flight.mcap"))]
    assert flight, sorted(logs.iterdir())
    summary = json.loads(run_gcs("logs", "summary", "--json", str(flight[-1])).stdout)
    battery = summary["battery"]
    assert battery["first_v"] == pytest.approx(3 * 3.62, abs=0.03)
    assert battery["min_cell_v"] < 3.3
    assert [f["name"] for f in battery["faults"]][:2] == ["battery_low", "battery_critical"]

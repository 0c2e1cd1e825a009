"""The vehicle's health end to end: ``gcs vehicle-emulator`` as PX4 and as ArduPilot, each
sending BATTERY_STATUS, its estimator's report (ESTIMATOR_STATUS, EKF_STATUS_REPORT),
RC_CHANNELS and GPS_RAW_INT as that firmware does, and ``gcs controller`` reducing them into
its status, its events, its arm checks and its flight log (real processes over UDP)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from tests.e2e.conftest import run_gcs
from tests.e2e.test_mavlink import _arm, _flight, _wait_event

FLAG_PREFIX = {"px4": "ESTIMATOR", "ardupilot": "EKF"}


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_health_fields_carry_the_emulators_values(tmp_path: Path, autopilot: str) -> None:
    """Disarmed: 0.4 A (the emulator's idle current), 4.2 V a cell is 100 %, a 3D fix of 12
    satellites, RC rssi 80 % (PX4 sends 80 as it is, ArduPilot 203 of 254), vision fused,
    the estimator ok."""
    emulator = ("--gps", "--rc")
    with _flight(tmp_path, autopilot, emulator=emulator) as (vehicle, _):
        st = vehicle.bus.wait_status(
            lambda s: (
                s.estimator is not None
                and s.battery_current_a is not None
                and s.gps_fix is not None
                and s.rc_rssi_pct is not None
            ),
            15.0,
        )
        last = vehicle.bus.latest_status()
        assert st is not None, last
        assert st.estimator == "ok" and st.estimator_reason == "", st
        assert st.battery_current_a == pytest.approx(0.4)
        assert st.battery_remaining_pct == 100
        assert (st.gps_fix, st.gps_satellites) == ("3D", 12)
        assert (st.rc, st.rc_rssi_pct, st.vision) == ("ok", 80, "fused")
        names = [e.name for e in vehicle.bus.snapshot_events()]
        assert "estimator" in names and "estimator_bad" not in names


@pytest.mark.slow  # ~7-10 s each unloaded, with two `gcs logs summary` runs
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_a_bad_estimator_refuses_arming_naming_the_flag(tmp_path: Path, autopilot: str) -> None:
    """The emulator's EKF loses its attitude: status says bad with the flag, the fault
    estimator_bad stands, arming is refused with the flag named, and the log's summary
    lists the problem and the firmware's own pre-arm text (severity CRITICAL)."""
    flag = f"{FLAG_PREFIX[autopilot]}_ATTITUDE"
    logs = tmp_path / "flight-logs"
    with _flight(
        tmp_path,
        autopilot,
        emulator=("--estimator-fault", "attitude"),
        controller=("--log-dir", str(logs)),
    ) as (vehicle, _):
        bus = vehicle.bus
        st = bus.wait_status(lambda s: s.estimator is not None, 15.0)
        assert st is not None, bus.latest_status()
        assert st.estimator == "bad" and flag in st.estimator_reason, st
        fault = _wait_event(bus, "estimator_bad", 10.0)
        assert fault.kind == "fault" and flag in fault.detail
        assert bus.wait_status(lambda s: "estimator_bad" in s.faults, 5.0) is not None
        # The other arm checks (parameters, stream rates) pass first; then only this one.
        error = ""
        deadline = time.monotonic() + 15.0
        for _ in range(60):
            reply = bus.command("arm")
            assert not reply.ok, reply
            error = reply.error or ""
            if "estimator" in error or time.monotonic() > deadline:
                break
            time.sleep(0.25)
        assert error.startswith("arm: the autopilot's estimator is bad") and flag in error, error
        # The firmware's own pre-arm text, 2 s after it first heard us.
        text = bus.wait_for(
            lambda: next(
                (
                    e
                    for e in list(bus.events)
                    if e.name == "statustext" and e.data.get("severity_name") == "CRITICAL"
                ),
                None,
            ),
            10.0,
        )
        assert text is not None and "EKF" in text.detail.upper(), bus.snapshot_events()
    flight = sorted(logs.glob("*-session.mcap"))  # never armed: no flight log, a session one
    assert flight, sorted(logs.iterdir())
    summary = json.loads(run_gcs("logs", "summary", "--json", str(flight[-1])).stdout)
    health = summary["health"]
    assert health["estimator_last"] == "bad"
    assert flag in health["estimator_problems"][0]["reason"]
    assert any("EKF" in w["text"] or "ekf2" in w["text"] for w in health["statustext_warnings"])
    text_out = run_gcs("logs", "summary", str(flight[-1])).stdout
    assert "estimator bad at the end" in text_out and flag in text_out


@pytest.mark.slow  # ~10 s each: the fault lasts 4 s after the controller is first heard
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_the_estimators_recovery_shows_both_ways(tmp_path: Path, autopilot: str) -> None:
    """The emulator's EKF loses its attitude, then recovers 4 s after it first heard the
    controller: the status goes bad (fault estimator_bad standing, arming refused with the
    flag named) then ok (the fault cleared, an estimator info event, arming allowed)."""
    flag = f"{FLAG_PREFIX[autopilot]}_ATTITUDE"
    emulator = ("--estimator-fault", "attitude", "--estimator-fault-s", "4")
    with _flight(tmp_path, autopilot, emulator=emulator) as (vehicle, _):
        bus = vehicle.bus
        st = bus.wait_status(lambda s: s.estimator == "bad" and "estimator_bad" in s.faults, 15.0)
        assert st is not None, bus.latest_status()
        assert flag in st.estimator_reason, st
        reply = bus.command("arm")
        assert not reply.ok, reply  # the estimator, or a check before it
        raised = _wait_event(bus, "estimator_bad", 5.0)
        assert raised.kind == "fault" and flag in raised.detail
        since = list(bus.events).index(raised) + 1
        st = bus.wait_status(
            lambda s: s.estimator == "ok" and "estimator_bad" not in s.faults, 20.0
        )
        assert st is not None, bus.latest_status()
        assert st.estimator_reason == "", st
        cleared = _wait_event(bus, "estimator_bad_cleared", 5.0, since=since)
        assert "estimator ok" in cleared.detail, cleared
        info = bus.wait_for(
            lambda: next(
                (
                    e
                    for e in list(bus.events)[since:]
                    if e.name == "estimator" and e.data.get("level") == "ok"
                ),
                None,
            ),
            5.0,
        )
        assert info is not None and info.kind == "info", bus.snapshot_events()
        assert list(bus.events).index(cleared) < list(bus.events).index(info)
        _arm(bus)
        assert bus.command("disarm").ok


def test_a_bad_estimator_fault_duration_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    from gcs.cli import main as gcs_main

    argv = ["vehicle-emulator", "--listen", "udpin:127.0.0.1:1", "--estimator-fault-s", "-1"]
    assert gcs_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--estimator-fault-s" in err and "Traceback" not in err

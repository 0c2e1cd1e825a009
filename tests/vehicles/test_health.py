"""The health reductions, on flag words and ratios worked out by hand from the MAVLink enums
(EKF_STATUS_FLAGS, ESTIMATOR_STATUS_FLAGS, MAV_SYS_STATUS_SENSOR)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import msgspec
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gcs.vehicles._handlers import HANDLERS, VehicleView
from gcs.vehicles.health import (
    EstimatorHealth,
    EstimatorWatch,
    ekf_status_health,
    estimator_status_health,
    gps_fix_name,
    rc_state,
    rssi_pct,
    severity_name,
    stale_estimator,
    vehicle_health,
    vision_state,
)

# 1 attitude + 2 horizontal velocity + 4 vertical velocity + 8 horizontal position (relative)
# + 32 height + 256 predicted horizontal position (relative): a vision-aided EKF.
VISION_AIDED = 1 + 2 + 4 + 8 + 32 + 256  # 303
# 1 + 4 + 32 + 128 (constant position mode): attitude and height, no horizontal aiding.
NO_AIDING = 1 + 4 + 32 + 128  # 165
R = 0.1


def test_a_vision_aided_ekf_with_small_ratios_is_ok_in_both_firmwares() -> None:
    assert ekf_status_health(VISION_AIDED, R, R, R, R) == EstimatorHealth("ok", "", 303)
    assert estimator_status_health(VISION_AIDED, R, R, R, R) == EstimatorHealth("ok", "", 303)


def test_constant_position_mode_is_ok_for_attitude_flight_and_bad_on_its_own_pose() -> None:
    h = ekf_status_health(NO_AIDING, R, R, R, R)
    assert h.level == "ok" and h.reason.startswith("EKF_CONST_POS_MODE")
    h = ekf_status_health(NO_AIDING, R, R, R, R, needs_position=True)
    assert h.level == "bad" and "EKF_CONST_POS_MODE" in h.reason and "mocap" in h.reason
    # 1 + 4 + 32: neither relative nor absolute horizontal position, no const-pos flag.
    h = estimator_status_health(37, R, R, R, R, needs_position=True)
    assert h.level == "bad" and "ESTIMATOR_POS_HORIZ_REL and _ABS not set" in h.reason


def test_px4_at_rest_on_gps_sets_const_pos_mode_with_a_position_and_is_ok() -> None:
    # 1023 = bits 1 to 512 all set: what PX4 SIH sends on the ground with a 3D fix
    # (measured; EKF2 sets CONST_POS_MODE while "vehicle_at_rest").
    assert estimator_status_health(1023, R, R, R, R, needs_position=True) == EstimatorHealth(
        "ok", "", 1023
    )


def test_lost_attitude_is_bad_and_names_the_flag() -> None:
    # 303 - 1: everything but the attitude.
    h = ekf_status_health(302, R, R, R, R)
    assert h.level == "bad" and h.reason == "EKF_ATTITUDE not set (no attitude estimate)"
    h = estimator_status_health(302, R, R, R, R)
    assert h.level == "bad" and h.reason.startswith("ESTIMATOR_ATTITUDE not set")


def test_ardupilot_uninitialised_and_no_ekf_are_bad() -> None:
    h = ekf_status_health(1024, 0.0, 0.0, 0.0, 0.0)  # EKF_UNINITIALIZED alone
    assert h.level == "bad" and h.reason.startswith("EKF_UNINITIALIZED")
    assert ekf_status_health(0, 0.0, 0.0, 0.0, 0.0).reason == "EKF flags 0 (no EKF running)"


def test_px4_accel_error_is_bad_and_gps_glitch_degraded() -> None:
    assert estimator_status_health(303 + 2048, R, R, R, R).level == "bad"
    h = estimator_status_health(303 + 1024, R, R, R, R)  # 1024: ESTIMATOR_GPS_GLITCH for PX4
    glitch = "ESTIMATOR_GPS_GLITCH (GPS disagrees with the EKF)"
    assert h == EstimatorHealth("degraded", glitch, 1327)
    h = ekf_status_health(303 + 32768, R, R, R, R)  # EKF_GPS_GLITCHING
    assert h.level == "degraded" and h.reason.startswith("EKF_GPS_GLITCHING")


def test_ratios_at_half_degrade_and_at_one_are_rejected() -> None:
    h = estimator_status_health(VISION_AIDED, R, R, R, 0.6)
    assert h == EstimatorHealth("degraded", "mag_ratio 0.60 >= 0.5", 303)
    h = estimator_status_health(VISION_AIDED, 1.3, R, R, R)
    assert h.level == "bad" and h.reason == "vel_ratio 1.30 >= 1 (measurements rejected)"
    h = ekf_status_health(VISION_AIDED, 1.0, R, R, R)
    assert h.level == "bad" and h.reason.startswith("velocity_variance 1.00 >= 1")
    # NaN: not reported, not a problem.
    assert estimator_status_health(VISION_AIDED, math.nan, R, R, R).level == "ok"


def test_two_ardupilot_variances_above_its_failsafe_threshold_are_bad() -> None:
    # 0.85 each: under 1.0, over FS_EKF_THRESH 0.8; one alone only degrades.
    assert ekf_status_health(VISION_AIDED, 0.85, R, R, R).level == "degraded"
    h = ekf_status_health(VISION_AIDED, 0.85, 0.85, R, R)
    assert h.level == "bad"
    assert h.reason == (
        "velocity_variance and pos_horiz_variance above 0.8 (Copter's EKF failsafe)"
    )
    # Height is not among Copter's failsafe variances.
    assert ekf_status_health(VISION_AIDED, 0.85, R, 0.85, R).level == "degraded"


@given(
    flags=st.integers(0, 0xFFFF),
    ratios=st.lists(st.floats(0.0, 5.0), min_size=4, max_size=4),
)
def test_the_level_is_never_better_than_the_worst_ratio(flags: int, ratios: list[float]) -> None:
    for h in (ekf_status_health(flags, *ratios), estimator_status_health(flags, *ratios)):
        assert h.level in ("ok", "degraded", "bad")
        if max(ratios) >= 1.0 or not flags & 1:
            assert h.level == "bad", h
        elif max(ratios) >= 0.5:
            assert h.level != "ok", h
        assert len(h.reason) <= 200 and "\n" not in h.reason


def test_the_watch_raises_on_bad_clears_on_recovery_and_is_quiet_when_nothing_changes() -> None:
    watch = EstimatorWatch()
    assert watch.update(None) == [] and watch.arm_refusal() is None
    ok = ekf_status_health(VISION_AIDED, R, R, R, R)
    assert [e.name for e in watch.update(ok)] == ["estimator"]
    assert watch.update(ok) == []
    bad = ekf_status_health(302, R, R, R, R)
    (fault,) = watch.update(bad)
    assert (fault.kind, fault.name) == ("fault", "estimator_bad")
    assert fault.detail == "estimator bad: EKF_ATTITUDE not set (no attitude estimate)"
    assert fault.data == {"level": "bad", "reason": bad.reason, "flags": 302}
    assert watch.arm_refusal() == (
        "arm: the autopilot's estimator is bad: EKF_ATTITUDE not set (no attitude estimate)"
    )
    assert [(e.kind, e.name) for e in watch.update(ok)] == [
        ("clear", "estimator_bad"),
        ("info", "estimator"),
    ]
    assert watch.arm_refusal() is None


def test_a_report_older_than_5_s_is_no_longer_ok_and_a_bad_one_stays_bad() -> None:
    ok = ekf_status_health(VISION_AIDED, R, R, R, R)
    assert stale_estimator(ok, 4.9, message="EKF_STATUS_REPORT") is ok
    aged = stale_estimator(ok, 5.1, message="EKF_STATUS_REPORT")
    assert aged == EstimatorHealth(
        "degraded", "no EKF_STATUS_REPORT for over 5 s (the last said ok)", 303
    )
    bad = estimator_status_health(302, R, R, R, R)
    assert stale_estimator(bad, 60.0, message="ESTIMATOR_STATUS") is bad
    assert stale_estimator(None, 60.0, message="ESTIMATOR_STATUS") is None
    # The watch hears the change once, and once more when reports come back.
    watch = EstimatorWatch()
    watch.update(ok)
    assert [e.detail for e in watch.update(aged)] == [f"estimator degraded: {aged.reason}"]
    assert watch.update(aged) == [] and [e.name for e in watch.update(ok)] == ["estimator"]


def test_sensor_bits_rssi_gps_and_severity_by_name() -> None:
    rc, vision = 65536, 128  # MAV_SYS_STATUS_SENSOR_RC_RECEIVER, _VISION_POSITION
    assert rc_state(rc, rc, rc) == "ok" and rc_state(rc, rc, 0) == "lost"
    assert rc_state(0, 0, 0) is None and rc_state(rc, 0, 0) is None  # not fitted, or off
    assert vision_state(vision, vision, vision) == "fused"
    assert vision_state(vision, vision, 0) == "unhealthy" and vision_state(0, 0, 0) is None
    assert (rssi_pct(254), rssi_pct(127), rssi_pct(0), rssi_pct(255)) == (100, 50, 0, None)
    # PX4 sends its receiver's percentage as it is: 80 is 80 %, 101-255 unknown.
    assert (rssi_pct(80, full=100), rssi_pct(101, full=100)) == (80, None)
    assert (gps_fix_name(0), gps_fix_name(3), gps_fix_name(6)) == ("no GPS", "3D", "RTK fixed")
    assert (severity_name(4), severity_name(2), severity_name(6)) == (
        "WARNING",
        "CRITICAL",
        "INFO",
    )


def test_battery_status_comes_before_sys_status_while_it_is_fresh() -> None:
    sys_status = {"present": 0, "enabled": 0, "health": 0, "current_ca": 250, "remaining": 40}
    fresh = {"current_ca": 512, "remaining": 55, "ns": 1_000_000_000}
    h = vehicle_health(
        now_ns=2_000_000_000,
        sys_status=sys_status,
        battery_status=fresh,
        estimator=None,
        rc_rssi=None,
        gps=(3, 12),
    )
    assert (h.battery_current_a, h.battery_remaining_pct) == (5.12, 55)
    assert (h.gps_fix, h.gps_satellites, h.estimator, h.rc) == ("3D", 12, None, None)
    # 10 s later BATTERY_STATUS is stale: SYS_STATUS's figures; -1 there is "not reported".
    h = vehicle_health(
        now_ns=11_000_000_000,
        sys_status=sys_status,
        battery_status=fresh,
        estimator=None,
        rc_rssi=203,
        gps=None,
    )
    assert (h.battery_current_a, h.battery_remaining_pct, h.rc_rssi_pct) == (2.5, 40, 80)
    unknown = {**sys_status, "current_ca": -1, "remaining": -1}
    h = vehicle_health(
        now_ns=0, sys_status=unknown, battery_status={}, estimator=None, rc_rssi=None, gps=None
    )
    assert (h.battery_current_a, h.battery_remaining_pct, h.gps_fix) == (None, None, None)


def _msg(kind: str, **fields: object) -> SimpleNamespace:
    return SimpleNamespace(get_type=lambda: kind, **fields)


def test_the_handlers_reduce_each_message_into_the_view() -> None:
    view = VehicleView()
    HANDLERS["EKF_STATUS_REPORT"](
        view,
        _msg(
            "EKF_STATUS_REPORT",
            flags=302,
            velocity_variance=R,
            pos_horiz_variance=R,
            pos_vert_variance=R,
            compass_variance=R,
        ),
        1,
    )
    assert view.estimator is not None and view.estimator.level == "bad"
    view = VehicleView(needs_position=True)
    HANDLERS["ESTIMATOR_STATUS"](
        view,
        _msg(
            "ESTIMATOR_STATUS",
            flags=NO_AIDING,
            vel_ratio=R,
            pos_horiz_ratio=R,
            pos_vert_ratio=R,
            mag_ratio=R,
        ),
        1,
    )
    assert view.estimator is not None and "ESTIMATOR_CONST_POS_MODE" in view.estimator.reason
    HANDLERS["BATTERY_STATUS"](view, _msg("", id=1, current_battery=9, battery_remaining=9), 5)
    assert view.battery_status == {}  # a second pack
    HANDLERS["BATTERY_STATUS"](view, _msg("", id=0, current_battery=730, battery_remaining=61), 5)
    assert view.battery_status == {"current_ca": 730, "remaining": 61, "ns": 5}
    HANDLERS["RC_CHANNELS"](view, _msg("", rssi=203), 5)
    HANDLERS["GPS_RAW_INT"](view, _msg("", fix_type=6, satellites_visible=20), 5)
    assert (view.rc_rssi, view.gps) == (203, (6, 20))
    ev = HANDLERS["STATUSTEXT"](view, _msg("", text="EKF3 IMU0 is using GPS", severity=4), 5)
    assert ev is not None and not isinstance(ev, tuple)
    assert getattr(ev, "data", None) == {"severity": 4, "severity_name": "WARNING"}


@pytest.mark.parametrize("severity", range(8))
def test_every_severity_has_a_name(severity: int) -> None:
    assert severity_name(severity).isupper()


def test_the_log_summary_keeps_the_extremes_the_problems_and_the_warnings() -> None:
    from gcs.logs._analysis import _Health, _health_lines

    h = _Health()
    assert h.summary() is None  # a sim flight: no health line
    for pct, amps, level in ((100, 0.4, "ok"), (81, 6.2, "degraded"), (80, 5.9, "ok")):
        status = SimpleNamespace(battery_remaining_pct=pct, battery_current_a=amps, estimator=level)
        h.status(status)
    ev = SimpleNamespace
    h.event(ev(name="estimator", kind="info", t=1.0, detail="", data={"level": "ok"}))
    h.event(
        ev(name="estimator", kind="info", t=2.0, detail="",
           data={"level": "degraded", "reason": "mag_ratio 0.60 >= 0.5"})
    )  # fmt: skip
    for t, severity in ((3.0, 4), (4.0, 6), (5.0, 2)):  # WARNING kept, INFO not, CRITICAL kept
        h.event(
            ev(name="statustext", kind="info", t=t, detail=f"text {t:g}",
               data={"severity": severity, "severity_name": severity_name(severity)})
        )  # fmt: skip
    s = h.summary()
    assert s is not None
    assert (s["min_battery_remaining_pct"], s["max_current_a"], s["estimator_last"]) == (
        80,
        6.2,
        "ok",
    )
    assert s["estimator_problems"] == [
        {"t": 2.0, "level": "degraded", "reason": "mag_ratio 0.60 >= 0.5"}
    ]
    assert [(w["t"], w["severity_name"]) for w in s["statustext_warnings"]] == [
        (3.0, "WARNING"),
        (5.0, "CRITICAL"),
    ]
    assert _health_lines(s) == [
        "  health: battery lowest 80 %, current up to 6.2 A, estimator ok at the end, 1 problem",
        "    t=2.0 s estimator degraded: mag_ratio 0.60 >= 0.5",
        "    t=3.0 s WARNING: text 3",
        "    t=5.0 s CRITICAL: text 5",
    ]


def test_the_status_panel_shows_the_health_colour_coded_and_nothing_for_the_sim() -> None:
    from gcs.bus.messages import LoopMsg, RmseMsg, Status
    from gcs.ui.panels import _health_row

    base = Status(
        vehicle="v", stamp_ns=1, t=0.0, armed=False, flight_state="DISARMED", plant="sim",
        controller="smc", gains={}, gains_rev=0, rmse_mm=RmseMsg(x=0.0, y=0.0, z=0.0),
        loop=LoopMsg(rate_hz=120.0, jitter_p99_ms=0.0, overruns=0),
    )  # fmt: skip
    assert _health_row(base) == []
    st = msgspec.structs.replace(
        base, plant="mavlink", battery_v=10.4, battery_remaining_pct=12, battery_current_a=5.9,
        faults=["battery_low"], estimator="bad", estimator_reason="EKF_ATTITUDE not set",
        rc="lost", gps_fix="3D", vision="fused",
    )  # fmt: skip
    ((name, row),) = _health_row(st)
    assert name == "Health"
    assert "<span style='color:#c80'>battery 10.40 V 12 % 5.9 A</span>" in row
    assert "color:#d00' title='EKF_ATTITUDE not set' data-testid='estimator'>bad</b>" in row
    assert "(EKF_ATTITUDE not set)" in row and "RC <span style='color:#d00'>lost</span>" in row
    assert row.endswith("GPS 3D, vision fused")

"""Failsafes: the pure state machine, then in the controller node on the sim plant."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.bus.messages import SimpleRequest, TakeoffRequest
from gcs.controller.node import ControllerNode, NodeConfig
from gcs.vehicles.failsafe import (
    FailsafeConfig,
    Failsafes,
    FailsafeState,
    PeriodMeter,
    stale_after_s,
)

W = 4.9


def _fs() -> Failsafes:
    return Failsafes(FailsafeConfig(), weight=W)


def _step(fs: Failsafes, t: float, **kw: object) -> tuple:
    args = {"airborne": True, "mocap_age_s": 0.0, "link_ok": True, "outside_fence": False}
    args.update(kw)
    return fs.update(t, **args)  # type: ignore[arg-type]


def test_mocap_stale_holds_level_then_descends_then_cuts() -> None:
    fs = _fs()
    assert _step(fs, 0.0) == (None, None)
    # Level at once; the reference stops only at twice the threshold (a real loss).
    assert _step(fs, 0.1, mocap_age_s=0.06) == (FailsafeState.MOCAP_HOLD, None)
    cmd = np.array([0.3, -0.2, 1.0, 9.0, 0.1])
    assert fs.override(cmd) and list(cmd) == [0.0, 0.0, 0.0, W, 0.0]
    assert _step(fs, 0.14, mocap_age_s=0.1) == (None, "hold")
    assert _step(fs, 0.15, mocap_age_s=0.11) == (None, None)  # once
    assert _step(fs, 0.6, mocap_age_s=0.51) == (FailsafeState.MOCAP_DESCENT, "land")
    assert fs.override(cmd) and cmd[3] == pytest.approx(0.9 * W)
    assert _step(fs, 0.7, mocap_age_s=0.2) == (None, None)  # still blind enough: descending
    assert _step(fs, 10.7, mocap_age_s=10.6) == (None, "off")


def test_mocap_back_ends_the_hold() -> None:
    fs = _fs()
    _step(fs, 0.0, mocap_age_s=0.1)
    assert _step(fs, 0.1, mocap_age_s=0.0) == (FailsafeState.NOMINAL, None)
    assert not fs.override(np.zeros(5))


def test_link_lost_lands_and_outranks_the_rest() -> None:
    fs = _fs()
    assert _step(fs, 0.0, link_ok=False, mocap_age_s=None, outside_fence=True) == (
        FailsafeState.LINK_LOST,
        "land",
    )
    assert _step(fs, 0.1) == (FailsafeState.NOMINAL, None)


def test_fence_holds_at_the_boundary_then_lands_and_ends_on_the_ground() -> None:
    fs = _fs()
    assert _step(fs, 0.0, outside_fence=True) == (FailsafeState.FENCE_HOLD, "hold")
    assert _step(fs, 1.0, outside_fence=False) == (None, None)
    assert _step(fs, 2.0) == (FailsafeState.FENCE_LAND, "land")
    assert _step(fs, 3.0, airborne=False) == (FailsafeState.NOMINAL, None)


def test_nothing_acts_on_the_ground() -> None:
    fs = _fs()
    assert _step(fs, 0.0, airborne=False, mocap_age_s=None, link_ok=False) == (None, None)


def test_config_is_checked() -> None:
    with pytest.raises(ValueError, match="failsafe mocap_descent_s must be in"):
        FailsafeConfig(mocap_hold_s=0.5, mocap_descent_s=0.1)


# ---- in the node, sim plant, ticked by hand ---------------------------------------------
def _run(n: ControllerNode, seconds: float) -> None:
    for _ in range(round(seconds * 120)):
        k = n.k + 1
        n._tick(k, k / 120.0)


def _names(n: ControllerNode, kind: str) -> list[str]:
    return [e.name for e in n._outbox if e.kind == kind]


def _airborne(n: ControllerNode) -> None:
    n.commands.apply("arm", SimpleRequest())
    n.commands.apply("takeoff", TakeoffRequest(height=1.0))


def test_geofence_breach_holds_then_lands() -> None:
    # A wind the 30° tilt limit cannot hold (m g tan 30° = 2.8 N) pushes it out of the fence.
    n = ControllerNode(NodeConfig(clock="sim", wind=(4.0, 0.0, 0.0)))
    try:
        _airborne(n)
        states = []
        for _ in range(12 * 12):
            _run(n, 1 / 12)
            states.append((n.failsafes.state, n.flight.state.value))
            if n.failsafes.state == FailsafeState.FENCE_LAND:
                break
        assert (FailsafeState.FENCE_HOLD, "HOVER") in states
        assert states[-1] == (FailsafeState.FENCE_LAND, "LANDING")
        assert "geofence" in _names(n, "fault") and "geofence" in n.status().faults
    finally:
        n.close()


def test_mocap_stale_in_the_node_levels_at_hover_thrust() -> None:
    n = ControllerNode(NodeConfig(clock="sim"))
    try:
        _airborne(n)
        _run(n, 6.0)
        assert n.flight.state.value == "HOVER"
        sample = n._mocap.sample
        n._mocap.sample = lambda truth: (sample(truth)[0], False)  # the mocap stops
        _run(n, 0.1)
        assert n.failsafes.state == FailsafeState.MOCAP_HOLD
        assert list(n.command) == [0.0, 0.0, 0.0, pytest.approx(0.5 * 9.8), 0.0]
        _run(n, 0.5)
        assert n.failsafes.state == FailsafeState.MOCAP_DESCENT
        assert n.flight.state.value == "LANDING"
        assert {"mocap_stale", "mocap_lost"} <= set(_names(n, "fault"))
        n._mocap.sample = sample  # back: the landing goes on under control
        _run(n, 0.1)
        assert n.failsafes.state == FailsafeState.NOMINAL
        _run(n, 8.0)
        assert n.flight.state.value == "DISARMED"
    finally:
        n.close()


def test_the_stale_threshold_is_three_measured_periods_never_under_the_floor() -> None:
    assert stale_after_s(None, floor_s=0.05) == 0.05
    assert stale_after_s(1 / 120, floor_s=0.05) == 0.05  # 25 ms: the floor
    assert stale_after_s(1 / 30, floor_s=0.05) == pytest.approx(0.1)
    assert stale_after_s(float("nan"), floor_s=0.05) == 0.05
    meter = PeriodMeter()
    assert meter.update(0, 0) is None
    assert meter.update(500_000_000, 15) is None  # under a window: not yet
    assert meter.update(1_000_000_000, 30) == pytest.approx(1 / 30)
    assert meter.update(2_000_000_000, 30) == pytest.approx(1 / 30)  # none came: kept


def test_a_single_late_pose_at_30_hz_never_drops_the_trajectory() -> None:
    """PX4's 30 Hz ODOMETRY with one message delayed to 65 ms (measured on PX4 SIH)."""
    fs = _fs()
    stale = stale_after_s(1 / 30, floor_s=0.05)
    for k, age in enumerate([0.0, 0.02, 0.033, 0.05, 0.065, 0.0]):
        assert _step(fs, k * 0.01, mocap_age_s=age, stale_s=stale) == (None, None)
    # A real loss: stale (level hold, no flight action), then the hold at twice that.
    assert _step(fs, 1.0, mocap_age_s=0.11, stale_s=stale) == (FailsafeState.MOCAP_HOLD, None)
    assert _step(fs, 1.1, mocap_age_s=0.21, stale_s=stale) == (None, "hold")
    # Never past the blind descent's own threshold, however slow the stream.
    fs = _fs()
    assert _step(fs, 0.0, mocap_age_s=0.51, stale_s=5.0)[0] == FailsafeState.MOCAP_DESCENT

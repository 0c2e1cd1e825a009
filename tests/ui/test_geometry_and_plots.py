"""Attitude quaternions of the 3D view, error colours, the plots' y range, and the
command table held against the real flight state machine."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.controller.flight import Flight, FlightLimits, FlightState, Refused
from gcs.core.trajectories import Hover
from gcs.ui._commands import ALLOWED_IN, allowed
from gcs.ui._geometry import error_colors, quat_from_euler, ray_at_height
from gcs.ui.plots import fit_range

angle = st.floats(-math.pi, math.pi, allow_nan=False)


def rotation(phi: float, theta: float, psi: float) -> np.ndarray:
    c, s = math.cos, math.sin
    rz = np.array([[c(psi), -s(psi), 0], [s(psi), c(psi), 0], [0, 0, 1]])
    ry = np.array([[c(theta), 0, s(theta)], [0, 1, 0], [-s(theta), 0, c(theta)]])
    rx = np.array([[1, 0, 0], [0, c(phi), -s(phi)], [0, s(phi), c(phi)]])
    return rz @ ry @ rx


def quat_matrix(w: float, x: float, y: float, z: float) -> np.ndarray:
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@settings(max_examples=100)
@given(angle, st.floats(-1.5, 1.5), angle)
def test_quaternion_is_eq3_rotation(phi: float, theta: float, psi: float) -> None:
    q = quat_from_euler(phi, theta, psi)
    assert sum(v * v for v in q) == pytest.approx(1.0)
    assert np.allclose(quat_matrix(*q), rotation(phi, theta, psi), atol=1e-12)


def test_positive_pitch_tilts_the_nose_down_toward_plus_x() -> None:
    # +θ accelerates toward +x: thrust (body z) leans toward +x.
    thrust_axis = quat_matrix(*quat_from_euler(0.0, 0.2, 0.0))[:, 2]
    assert thrust_axis[0] > 0
    thrust_axis = quat_matrix(*quat_from_euler(0.2, 0.0, 0.0))[:, 2]
    assert thrust_axis[1] < 0  # +φ toward -y


def test_error_colours_run_green_to_red() -> None:
    c = error_colors(np.array([0.0, 25.0, 50.0, 500.0]))
    assert c[0, 1] > 200 and c[0, 0] < 30  # green
    assert c[1, 0] > 200 and c[1, 1] > 200  # yellow
    assert c[2, 0] > 200 and c[2, 1] < 40  # red
    assert (c[3] == c[2]).all()


def test_fit_range_keeps_a_range_that_fits_and_grows_one_that_does_not() -> None:
    r = fit_range(None, 0.0, 1.0)
    assert r == pytest.approx((-0.1, 1.1))
    assert fit_range(r, 0.2, 0.9) is None  # fits, not too wide: keep
    assert fit_range(r, 0.0, 2.0) == pytest.approx((-0.2, 2.2))
    assert fit_range(r, 0.5, 0.51) is not None  # four times too wide: shrink
    assert fit_range(None, 1.0, 1.0, min_span=0.02) == pytest.approx((0.998, 1.002))
    assert fit_range(None, math.nan, 1.0) is None


def _flight_in(state: FlightState) -> Flight:
    f = Flight(FlightLimits())
    est = np.zeros(12)
    f.set_trajectory(Hover(position=(0.0, 0.0, 1.0), duration=5.0))
    path = {
        FlightState.DISARMED: [],
        FlightState.ARMED: ["arm"],
        FlightState.TAKEOFF: ["arm", "takeoff"],
        FlightState.HOVER: ["arm", "takeoff", "hold"],
        FlightState.TRACKING: ["arm", "takeoff", "hold", "start"],
        FlightState.LANDING: ["arm", "takeoff", "land"],
        FlightState.ESTOP: ["estop"],
    }[state]
    for name in path:
        if name == "takeoff":
            f.takeoff(0.0, est, height=1.0)
        elif name == "arm":
            f.arm(0.0, est)
        else:
            getattr(f, name)(0.0)
    assert f.state == state
    return f


@pytest.mark.parametrize("state", list(FlightState))
@pytest.mark.parametrize(
    "command", ["arm", "disarm", "takeoff", "start", "resume", "hold", "land", "reset"]
)
def test_button_table_matches_the_flight_state_machine(state: FlightState, command: str) -> None:
    f = _flight_in(state)
    est = np.zeros(12)
    try:
        if command == "arm":
            f.needs_reset = False
            f.arm(0.0, est)
        elif command == "takeoff":
            f.takeoff(0.0, est, height=1.0)
        elif command == "reset":
            f.reset_done(est)
        elif command == "resume":
            f.resume_at = 1.0  # as a Hold while tracking leaves it: only the state decides
            f.resume(0.0)
        else:
            getattr(f, command)(0.0)
        accepted = True
    except Refused:
        accepted = False
    if command == "disarm" and state == FlightState.DISARMED:
        assert not allowed(command, state.value)  # a no-op there: the button stays off
        return
    assert allowed(command, state.value) == accepted, (command, state)


def test_estop_is_always_allowed() -> None:
    assert all(allowed("estop", s) for s in [*ALLOWED_IN["estop"], None, "?"])


def test_a_click_ray_meets_the_waypoint_plane() -> None:
    # From (0, -4, 3) looking down at 45 degrees toward +y: meets z = 1 two metres on.
    p = ray_at_height((0.0, -4.0, 3.0), (0.0, 1.0 / math.sqrt(2), -1.0 / math.sqrt(2)), 1.0)
    assert p == pytest.approx((0.0, -2.0, 1.0))
    assert ray_at_height((0.0, 0.0, 3.0), (1.0, 0.0, 0.0), 1.0) is None  # parallel
    assert ray_at_height((0.0, 0.0, 3.0), (0.0, 0.0, 1.0), 1.0) is None  # looking away


def test_plots_are_decimated_with_the_newest_sample_at_zero() -> None:
    """Each redraw sends at most 30 points a second of the 15 s window, the newest sample
    sits at 0 s ago, and a gain change is marked once."""
    import viser

    from gcs.bus.session import free_tcp_port
    from gcs.ui._buffer import COL, COLUMNS
    from gcs.ui.plots import POINTS_PER_S, WINDOW_S, LivePlots

    server = viser.ViserServer(host="127.0.0.1", port=free_tcp_port(), verbose=False)
    try:
        plots = LivePlots(server.gui)
        n = 120 * 20  # 20 s of telemetry at 120 Hz
        rows = np.zeros((n, len(COLUMNS)))
        rows[:, COL["t"]] = np.arange(n) / 120.0
        rows[:, COL["x"]] = np.sin(rows[:, COL["t"]])
        rows[n // 2 :, COL["gains_rev"]] = 1.0  # one gain change, 10 s ago
        assert plots.update(rows)
        for handle in plots.handles:
            data = handle.data
            assert len(data[0]) <= WINDOW_S * POINTS_PER_S + 1
            assert data[0][-1] == 0.0 and data[0][0] >= -WINDOW_S
        x_plot = plots.handles[0].data
        np.testing.assert_allclose(x_plot[1][-1], math.sin(rows[-1, COL["t"]]), atol=1e-6)
        marks = x_plot[-1]
        assert np.isfinite(marks).sum() == 1  # the one gain change, marked once
    finally:
        server.stop()

"""Tests for gcs.core.trajectories: generators, waypoint spline, feasibility, text, registry.

Expected values are derived by hand from the formulas in the docstrings, not taken from
the code under test.
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.core import layout
from gcs.core.trajectories import (
    GENERATORS,
    Circle,
    Fig7Tour,
    Figure8,
    Helix,
    Hover,
    Step,
    Trajectory,
    TrajectoryBase,
    Violation,
    WaypointSpline,
    check_feasibility,
    format_waypoints,
    make_trajectory,
    parse_waypoints,
    sample_at,
)

POS, VEL, ACC = layout.REF_POS, layout.REF_VEL, layout.REF_ACC
PSI, PSI_DOT, PSI_DDOT = layout.REF_PSI, layout.REF_PSI_DOT, layout.REF_PSI_DDOT
EPS = float(np.finfo(np.float64).eps)

# --------------------------------------------------------------------------- analytic


def test_circle_starts_on_the_circle_and_runs_counter_clockwise() -> None:
    cx, cy, cz, r, period = 1.0, -2.0, 1.5, 0.8, 8.0
    w = 2 * math.pi / period
    circle = Circle(center=(cx, cy, cz), radius=r, period=period, laps=2)
    start = sample_at(circle, 0.0)
    np.testing.assert_allclose(start[POS], [cx + r, cy, cz], atol=1e-15)
    np.testing.assert_allclose(start[VEL], [0.0, r * w, 0.0], atol=1e-15)
    quarter = sample_at(circle, period / 4)
    np.testing.assert_allclose(quarter[POS], [cx, cy + r, cz], atol=1e-14)
    np.testing.assert_allclose(quarter[VEL], [-r * w, 0.0, 0.0], atol=1e-14)
    assert circle.duration == 2 * period


def test_circle_acceleration_is_centripetal() -> None:
    circle = Circle(center=(0.0, 0.0, 1.0), radius=0.5, period=10.0)
    w = 2 * math.pi / 10.0
    rows = circle.sample(np.linspace(0.0, circle.duration, 101))
    np.testing.assert_allclose(np.linalg.norm(rows[:, ACC], axis=1), 0.5 * w**2, rtol=1e-12)
    # Points at the centre: a = -ω² (p - c).
    np.testing.assert_allclose(rows[:, ACC], -(w**2) * (rows[:, POS] - [0.0, 0.0, 1.0]), atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(rows[:, VEL], axis=1), 0.5 * w, rtol=1e-12)


def test_circle_initial_state_is_on_the_reference_and_level() -> None:
    circle = Circle(radius=0.5, period=10.0, yaw=0.3)
    state = circle.initial_state()
    assert state.shape == (layout.STATE_SIZE,)
    np.testing.assert_allclose(state[layout.X : layout.Z + 1], [0.5, 0.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(
        state[layout.VX : layout.VZ + 1], [0.0, 0.5 * 2 * math.pi / 10, 0.0], atol=1e-15
    )
    assert state[layout.PSI] == 0.3
    assert state[[layout.PHI, layout.THETA, layout.PHI_DOT, layout.THETA_DOT]].tolist() == [0] * 4


def test_helix_climbs_at_a_constant_rate() -> None:
    helix = Helix(center=(0.0, 0.0, 1.0), radius=0.5, period=10.0, laps=3, climb_per_lap=0.2)
    one_lap = sample_at(helix, 10.0)
    np.testing.assert_allclose(one_lap[POS], [0.5, 0.0, 1.2], atol=1e-14)
    np.testing.assert_allclose(one_lap[VEL], [0.0, 0.5 * 2 * math.pi / 10, 0.02], atol=1e-14)
    assert sample_at(helix, helix.duration)[2] == pytest.approx(1.6)


def test_figure8_crosses_its_centre() -> None:
    a, period = 0.5, 10.0
    w = 2 * math.pi / period
    fig = Figure8(center=(1.0, 1.0, 2.0), size=a, period=period)
    start = sample_at(fig, 0.0)
    np.testing.assert_allclose(start[POS], [1.0, 1.0, 2.0], atol=1e-15)
    np.testing.assert_allclose(start[VEL], [a * w, a * w, 0.0], atol=1e-15)
    # A quarter period: x = a sin(π/2) = a, y = (a/2) sin(π) = 0, velocity (0, -aω).
    quarter = sample_at(fig, period / 4)
    np.testing.assert_allclose(quarter[POS], [1.0 + a, 1.0, 2.0], atol=1e-14)
    np.testing.assert_allclose(quarter[VEL], [0.0, -a * w, 0.0], atol=1e-14)
    np.testing.assert_allclose(quarter[ACC], [-a * w**2, 0.0, 0.0], atol=1e-14)
    half = sample_at(fig, period / 2)
    np.testing.assert_allclose(half[POS], [1.0, 1.0, 2.0], atol=1e-14)


def test_hover_and_step() -> None:
    hover = Hover(position=(1.0, 2.0, 3.0), yaw=0.5, duration=7.0)
    rows = hover.sample([0.0, 3.0, 7.0, 100.0])
    expected = np.zeros(layout.REF_SIZE)
    expected[POS] = [1.0, 2.0, 3.0]
    expected[PSI] = 0.5
    np.testing.assert_array_equal(rows, np.tile(expected, (4, 1)))
    assert hover.duration == 7.0

    step = Step(hover=(0.0, 0.0, 1.0), offset=(0.5, -0.25, 0.1), duration=10.0, yaw=0.2)
    np.testing.assert_array_equal(step.sample(5.0)[0, POS], [0.0, 0.0, 1.0])
    state = step.initial_state()
    np.testing.assert_allclose(state[layout.X : layout.Z + 1], [0.5, -0.25, 1.1])
    assert state[layout.VX : layout.VZ + 1].tolist() == [0.0, 0.0, 0.0]
    assert state[layout.PSI] == 0.2


def test_outside_the_duration_the_reference_holds_the_end_at_rest() -> None:
    circle = Circle(radius=0.5, period=10.0, laps=1)
    before, after = circle.sample([-5.0, 15.0])
    np.testing.assert_allclose(before[POS], [0.5, 0.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(after[POS], [0.5, 0.0, 1.0], atol=1e-14)
    assert before[VEL].tolist() == after[VEL].tolist() == [0.0, 0.0, 0.0]
    assert before[ACC].tolist() == after[ACC].tolist() == [0.0, 0.0, 0.0]


def test_sample_accepts_scalars_and_arrays_and_rejects_non_finite_times() -> None:
    circle = Circle()
    assert circle.sample(1.0).shape == (1, layout.REF_SIZE)
    assert circle.sample([[0.0, 1.0], [2.0, 3.0]]).shape == (4, layout.REF_SIZE)
    assert circle.sample(np.array([], dtype=np.float64)).shape == (0, layout.REF_SIZE)
    assert sample_at(circle, 1.0).shape == (layout.REF_SIZE,)
    with pytest.raises(ValueError, match="trajectory sample times must be finite, got nan"):
        circle.sample([0.0, math.nan])


@pytest.mark.parametrize("cls", list(GENERATORS.values()))
def test_generators_are_frozen_keyword_only_trajectories(cls: type[TrajectoryBase]) -> None:
    traj = cls()
    assert isinstance(traj, Trajectory)
    assert dataclasses.is_dataclass(traj)
    assert math.isfinite(traj.duration) and traj.duration > 0
    with pytest.raises(dataclasses.FrozenInstanceError):
        traj.duration = 1.0
    with pytest.raises(TypeError):
        cls(1.0)
    assert traj.initial_state().shape == (layout.STATE_SIZE,)


def test_parameters_are_normalised_to_floats_and_tuples() -> None:
    circle = Circle(center=[1, 2, 3], radius=1, laps=2.0)  # type: ignore[arg-type]
    assert circle.center == (1.0, 2.0, 3.0)
    assert isinstance(circle.radius, float)
    assert circle.laps == 2 and isinstance(circle.laps, int)
    assert hash(circle) == hash(Circle(center=(1.0, 2.0, 3.0), radius=1.0, laps=2))


@pytest.mark.parametrize(
    ("cls", "params", "message"),
    [
        (Circle, {"radius": -1}, "circle radius must be in (0, 50] m, got -1"),
        (Circle, {"radius": 0.0}, "circle radius must be in (0, 50] m, got 0"),
        (Circle, {"radius": math.nan}, "circle radius must be in (0, 50] m, got nan"),
        (Circle, {"radius": math.inf}, "circle radius must be in (0, 50] m, got inf"),
        (Circle, {"radius": "1"}, "circle radius must be a number in (0, 50] m, got '1'"),
        (Circle, {"radius": True}, "circle radius must be a number in (0, 50] m, got True"),
        (Circle, {"period": 0.5}, "circle period must be in [1, 3600] s, got 0.5"),
        (Circle, {"laps": 2.5}, "circle laps must be an integer in [1, 1000], got 2.5"),
        (Circle, {"laps": 0}, "circle laps must be an integer in [1, 1000], got 0"),
        (Circle, {"yaw": 45.0}, "circle yaw must be in [-2π, 2π] rad, got 45"),
        (
            Circle,
            {"center": (0.0, 1.0)},
            "circle center must be 3 numbers (x, y, z) each in [-1000, 1000] m, got (0, 1)",
        ),
        (
            Circle,
            {"center": (0.0, math.nan, 1.0)},
            "circle center must be 3 numbers (x, y, z) each in [-1000, 1000] m, got (0, nan, 1)",
        ),
        (Helix, {"radius": 60}, "helix radius must be in (0, 50] m, got 60"),
        (Helix, {"climb_per_lap": 51}, "helix climb_per_lap must be in [-50, 50] m, got 51"),
        (Figure8, {"size": 0}, "figure8 size must be in (0, 50] m, got 0"),
        (Figure8, {"laps": 1001}, "figure8 laps must be an integer in [1, 1000], got 1001"),
        (Hover, {"duration": 0}, "hover duration must be in (0, 86400] s, got 0"),
        (Hover, {"duration": 1e6}, "hover duration must be in (0, 86400] s, got 1e+06"),
        (
            Step,
            {"offset": (11.0, 0.0, 0.0)},
            "step offset must be 3 numbers (x, y, z) each in [-10, 10] m, got (11, 0, 0)",
        ),
        (Fig7Tour, {"scale": 0}, "fig7 scale must be in (0, 10], got 0"),
        (Fig7Tour, {"duration": 4}, "fig7 duration must be in [5, 3600] s, got 4"),
        (Fig7Tour, {"height": 0.1}, "fig7 height must be in [0.3, 100] m, got 0.1"),
    ],
)
def test_bad_parameters_raise_one_line_value_errors(
    cls: type[TrajectoryBase], params: dict[str, Any], message: str
) -> None:
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        cls(**params)


def test_fig7_tour_stays_in_the_flight_area_and_turns_to_45_degrees() -> None:
    tour = Fig7Tour()
    assert tour.duration == 30.0
    rows = tour.sample(np.linspace(0.0, 30.0, 3001))
    assert np.abs(rows[:, 0]).max() <= 1.5 and np.abs(rows[:, 1]).max() <= 1.5
    assert rows[:, 2].min() >= 0.5 and rows[:, 2].max() <= 2.0
    assert np.ptp(rows[:, 2]) > 0.5  # really three-dimensional
    assert math.degrees(rows[:, PSI].max()) == pytest.approx(45.0, abs=1.0)
    np.testing.assert_array_equal(rows[0, POS], [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(rows[-1, POS], [0.0, 0.0, 1.0])
    assert rows[-1, PSI] == 0.0
    assert check_feasibility(tour, tilt_max_rad=math.radians(30.0) / 2) == []
    # Height moves the tour, scale stretches it about its start: p = height + scale · offset.
    lifted = Fig7Tour(height=2.0, scale=2.0).sample(15.0)[0]
    np.testing.assert_allclose(lifted[POS], 2.0 * rows[1500, POS], rtol=1e-12)


# Random valid parameters for every generator (the ranges in the error messages).
_coord = st.floats(-1000.0, 1000.0)
_center = st.tuples(_coord, _coord, _coord)
_yaw = st.floats(-2 * math.pi, 2 * math.pi)
_period = st.floats(1.0, 3600.0)
_radius = st.floats(1e-3, 50.0)
_laps = st.integers(1, 1000)
_GENERATOR_PARAMS: dict[str, st.SearchStrategy[dict[str, Any]]] = {
    "hover": st.fixed_dictionaries(
        {"position": _center, "yaw": _yaw, "duration": st.floats(1e-3, 86400.0)}
    ),
    "step": st.fixed_dictionaries(
        {
            "hover": _center,
            "offset": st.tuples(*[st.floats(-10.0, 10.0)] * 3),
            "duration": st.floats(1e-3, 86400.0),
            "yaw": _yaw,
        }
    ),
    "circle": st.fixed_dictionaries(
        {"center": _center, "radius": _radius, "period": _period, "laps": _laps, "yaw": _yaw}
    ),
    "helix": st.fixed_dictionaries(
        {
            "center": _center,
            "radius": _radius,
            "period": _period,
            "laps": _laps,
            "climb_per_lap": st.floats(-50.0, 50.0),
            "yaw": _yaw,
        }
    ),
    "figure8": st.fixed_dictionaries(
        {"center": _center, "size": _radius, "period": _period, "laps": _laps, "yaw": _yaw}
    ),
    "fig7": st.fixed_dictionaries(
        {
            "scale": st.floats(1e-2, 10.0),
            "duration": st.floats(5.0, 3600.0),
            "height": st.floats(0.3, 100.0),
        }
    ),
}


def _time_scale(traj: Trajectory) -> float:
    """The shortest time over which the reference changes shape, s."""
    if isinstance(traj, Circle | Figure8):
        return traj.period / (2 * math.pi) / (2.0 if isinstance(traj, Figure8) else 1.0)
    if isinstance(traj, Fig7Tour):
        return float(traj.spline.segment_times.min())
    return traj.duration


def _derivative_bounds(
    traj: Trajectory,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Per-column bounds on the 3rd and 4th derivatives of position and yaw.

    Hand-derived for the closed forms; for the spline, estimated from differences of the
    acceleration on a grid of 20000 steps (doubled, since a grid can miss the peak).
    """
    if isinstance(traj, Circle):  # Helix too: its climb is linear
        w = 2 * math.pi / traj.period
        r = traj.radius
        return np.array([r * w**3, r * w**3, 0.0, 0.0]), np.array([r * w**4, r * w**4, 0.0, 0.0])
    if isinstance(traj, Figure8):
        w = 2 * math.pi / traj.period
        a = traj.size
        return (
            np.array([a * w**3, 4 * a * w**3, 0.0, 0.0]),
            np.array([a * w**4, 8 * a * w**4, 0.0, 0.0]),
        )
    if isinstance(traj, Fig7Tour):
        t = np.linspace(0.0, traj.duration, 20001)
        dt = t[1] - t[0]
        rows = traj.sample(t)
        acc = np.column_stack([rows[:, ACC], rows[:, PSI_DDOT]])
        jerk = np.abs(np.diff(acc, axis=0)).max(axis=0) / dt
        snap = np.abs(np.diff(acc, 2, axis=0)).max(axis=0) / dt**2
        return 2 * jerk, 2 * snap
    return np.zeros(4), np.zeros(4)


@settings(max_examples=40, deadline=None)
@given(data=st.data(), name=st.sampled_from(sorted(_GENERATOR_PARAMS)))
def test_velocity_and_acceleration_are_derivatives(data: st.DataObject, name: str) -> None:
    traj = make_trajectory(name, **data.draw(_GENERATOR_PARAMS[name]))
    step = 1e-4 * min(_time_scale(traj), 1.0)
    t0 = data.draw(st.floats(step, traj.duration - step))
    times = np.array([t0 - step, t0, t0 + step])
    before, at, after = traj.sample(times)
    spacing = float(times[2] - times[0])  # exact, unlike 2 · step once t0 is large
    jerk, snap = _derivative_bounds(traj)

    def central(lin: slice, ang: int) -> npt.NDArray[np.float64]:
        diff: npt.NDArray[np.float64] = np.append(
            after[lin] - before[lin], after[ang] - before[ang]
        )
        return diff / spacing

    value = np.append(at[POS], at[PSI])
    rate = np.append(at[VEL], at[PSI_DOT])
    accel = np.append(at[ACC], at[PSI_DDOT])
    # Central difference: truncation error <= step²/6 · |f'''|. Rounding: some ulp of f
    # (a quintic's evaluation takes a few dozen roundings), plus f' times the ulp of t (the
    # phase ωt of a periodic curve carries it), over step.
    rounding = 32 * EPS * (np.abs(value) + np.abs(rate) * t0 + 1.0) / step
    np.testing.assert_array_less(np.abs(central(POS, PSI) - rate), step**2 / 6 * jerk + rounding)
    rounding = 32 * EPS * (np.abs(rate) + np.abs(accel) * t0 + 1.0) / step
    np.testing.assert_array_less(
        np.abs(central(VEL, PSI_DOT) - accel), step**2 / 6 * snap + rounding
    )


# ----------------------------------------------------------------------------- spline


def _random_spline(data: st.DataObject, *, min_points: int = 2) -> WaypointSpline:
    n = data.draw(st.integers(min_points, 8))
    points = data.draw(st.lists(st.tuples(*[st.floats(-10, 10)] * 3), min_size=n, max_size=n))
    gaps = data.draw(st.lists(st.floats(0.2, 10.0), min_size=n - 1, max_size=n - 1))
    yaws = data.draw(st.lists(st.floats(-math.pi, math.pi), min_size=n, max_size=n))
    return WaypointSpline(points, np.concatenate([[0.0], np.cumsum(gaps)]), yaws)


def test_two_point_spline_is_the_minimum_jerk_polynomial() -> None:
    spline = WaypointSpline([[0.0, 0.0, 1.0], [2.0, -1.0, 1.5]], [0.0, 4.0])
    t = np.linspace(0.0, 4.0, 41)
    tau = t / 4.0
    shape = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    rate = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / 4.0
    accel = (60 * tau - 180 * tau**2 + 120 * tau**3) / 16.0
    delta = np.array([2.0, -1.0, 0.5])
    rows = spline.sample(t)
    np.testing.assert_allclose(rows[:, POS], [0.0, 0.0, 1.0] + shape[:, None] * delta, atol=1e-14)
    np.testing.assert_allclose(rows[:, VEL], rate[:, None] * delta, atol=1e-14)
    np.testing.assert_allclose(rows[:, ACC], accel[:, None] * delta, atol=1e-14)


def _dense_c4_quintic(
    values: npt.NDArray[np.float64], knots: npt.NDArray[np.float64], t: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """Reference solution: the C4 quintic spline from one dense linear system (1-D)."""
    n = len(knots) - 1
    h = np.diff(knots)

    def row(k: int, s: float, order: int) -> npt.NDArray[np.float64]:
        r = np.zeros(6 * n)
        for j in range(order, 6):
            r[6 * k + j] = math.perm(j, order) * s ** (j - order)
        return r

    rows, rhs = [], []
    for k in range(n):
        rows += [row(k, 0.0, 0), row(k, h[k], 0)]
        rhs += [values[k], values[k + 1]]
        if k + 1 < n:
            for order in range(1, 5):
                rows.append(row(k, h[k], order) - row(k + 1, 0.0, order))
                rhs.append(0.0)
    for order in (1, 2):
        rows += [row(0, 0.0, order), row(n - 1, h[-1], order)]
        rhs += [0.0, 0.0]
    coeffs = np.linalg.solve(np.array(rows), np.array(rhs)).reshape(n, 6)
    seg = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, n - 1)
    s = t - knots[seg]
    result: npt.NDArray[np.float64] = np.einsum("nj,nj->n", coeffs[seg], s[:, None] ** np.arange(6))
    return result


@settings(max_examples=30, deadline=None)
@given(data=st.data())
def test_spline_is_the_c4_quintic_through_its_waypoints(data: st.DataObject) -> None:
    spline = _random_spline(data)
    rows = spline.sample(spline.knots)
    np.testing.assert_array_equal(rows[[0, -1]][:, POS], spline.points[[0, -1]])
    np.testing.assert_allclose(rows[:, POS], spline.points, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rows[:, PSI], spline.yaws, rtol=0, atol=1e-12)
    # Zero velocity and acceleration at both ends, exactly.
    for col in (VEL, ACC):
        assert not rows[[0, -1]][:, col].any()
    assert not rows[[0, -1]][:, [PSI_DOT, PSI_DDOT]].any()

    t = np.linspace(0.0, spline.duration, 97)
    for axis in range(3):
        expected = _dense_c4_quintic(spline.points[:, axis], spline.knots, t)
        np.testing.assert_allclose(spline.sample(t)[:, axis], expected, rtol=0, atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(data=st.data())
def test_spline_is_continuous_to_acceleration_at_its_knots(data: st.DataObject) -> None:
    spline = _random_spline(data, min_points=3)
    delta = 1e-7
    interior = spline.knots[1:-1]
    left, right = spline.sample(interior - delta), spline.sample(interior + delta)
    dense = spline.sample(np.linspace(0.0, spline.duration, 5001))
    speed, accel = np.abs(dense[:, VEL]).max(), np.abs(dense[:, ACC]).max()
    dt = spline.duration / 5000
    jerk = np.abs(np.diff(dense[:, ACC], axis=0)).max() / dt
    # Across 2δ a continuous quantity changes by at most 2δ · max|derivative|.
    rounding = 1e-10
    assert np.abs(right[:, POS] - left[:, POS]).max() <= 2 * delta * speed * 2 + rounding
    assert np.abs(right[:, VEL] - left[:, VEL]).max() <= 2 * delta * accel * 2 + rounding
    assert np.abs(right[:, ACC] - left[:, ACC]).max() <= 2 * delta * jerk * 2 + rounding


def test_spline_stays_accurate_when_segment_times_differ_600_fold() -> None:
    # The jerk-energy equations weigh a segment by h^-5, so a short segment next to a long
    # one costs digits: about 1e-8 of the path's extent here (checked against an exact
    # rational solve), against 1e-12 or better for ratios up to 100 (the hypothesis test).
    points = np.array([[0, 0, 1], [0.05, 0, 1], [5, 5, 2], [5.1, 5, 2], [0, 0, 1]], float)
    knots = np.array([0.0, 0.05, 30.0, 30.1, 90.0])
    spline = WaypointSpline(points, knots)
    t = np.concatenate([np.linspace(0, 0.1, 50), np.linspace(29, 31, 50), [60.0]])
    for axis in range(3):
        expected = _dense_c4_quintic(points[:, axis], knots, t)
        scale = np.abs(expected).max()
        np.testing.assert_allclose(spline.sample(t)[:, axis], expected, rtol=0, atol=1e-8 * scale)


def test_yaw_turns_the_short_way() -> None:
    spline = WaypointSpline([[0, 0, 1], [0, 0, 1]], [0.0, 10.0], np.radians([350.0, 10.0]))
    rows = spline.sample(np.linspace(0.0, 10.0, 101))
    yaw = np.degrees(rows[:, PSI])
    assert yaw[0] == pytest.approx(-10.0) and yaw[-1] == pytest.approx(10.0)
    assert yaw[50] == pytest.approx(0.0, abs=1e-12)  # through 0°, not 180°
    assert np.all(np.diff(yaw) >= 0.0) and np.all(rows[1:-1, PSI_DOT] > 0.0)
    # Each step takes the short way, so the yaw keeps winding instead of jumping back.
    zigzag = WaypointSpline([[0, 0, 1]] * 3, [0, 1, 2], np.radians([170.0, -170.0, 170.0]))
    np.testing.assert_allclose(np.degrees(zigzag.yaws), [170.0, 190.0, 170.0])


def test_from_speed_sets_segment_times_from_distance() -> None:
    points = [[0, 0, 1], [2, 0, 1], [2, 0, 1], [2, 3, 1]]
    spline = WaypointSpline.from_speed(points, cruise_speed=0.5, min_segment_time=1.5)
    np.testing.assert_allclose(spline.segment_times, [4.0, 1.5, 6.0])
    np.testing.assert_allclose(spline.knots, [0.0, 4.0, 5.5, 11.5])
    assert spline.duration == 11.5
    with pytest.raises(ValueError, match=r"^waypoint spline cruise_speed must be in \(0, 20\]"):
        WaypointSpline.from_speed(points, cruise_speed=0.0)


def test_segment_of() -> None:
    spline = WaypointSpline([[0, 0, 1], [1, 0, 1], [2, 0, 1]], [0.0, 1.0, 3.0])
    assert spline.segment_count == 2
    assert spline.segment_of(0.0) == 0 and spline.segment_of(0.999) == 0
    assert spline.segment_of(1.0) == 1 and spline.segment_of(3.0) == 1
    assert spline.segment_of(-1.0) == 0 and spline.segment_of(9.0) == 1
    np.testing.assert_array_equal(spline.segment_of(np.array([0.5, 2.0, 3.0])), [0, 1, 1])


def test_spline_holds_its_ends_outside_its_duration_and_is_read_only() -> None:
    spline = WaypointSpline([[0, 0, 1], [1, 2, 3]], [0.0, 2.0], [0.0, 1.0])
    before, after = spline.sample([-1.0, 5.0])
    np.testing.assert_array_equal(before[POS], [0, 0, 1])
    np.testing.assert_array_equal(after[POS], [1, 2, 3])
    assert after[PSI] == 1.0 and not after[[PSI_DOT, PSI_DDOT]].any()
    with pytest.raises(ValueError, match="read-only"):
        spline.points[0, 0] = 5.0
    state = spline.initial_state()
    np.testing.assert_array_equal(state[:3], [0, 0, 1])


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ([[0, 0, 1]], [0.0]),
            "waypoint spline points must have shape (N, 3) with N >= 2, got (1, 3)",
        ),
        (
            ([[0, 0], [1, 1]], [0.0, 1.0]),
            "waypoint spline points must have shape (N, 3) with N >= 2, got (2, 2)",
        ),
        (
            ([[0, 0, 1], [0, math.inf, 1]], [0.0, 1.0]),
            "waypoint spline points must be finite and in [-1000, 1000] m; waypoint 1 is "
            "(0, inf, 1)",
        ),
        (
            ([[0, 0, 1], [1, 0, 1]], [0.0]),
            "waypoint spline times must have shape (2,) to match the points, got (1,)",
        ),
        (([[0, 0, 1], [1, 0, 1]], [0.5, 1.0]), "waypoint spline times must start at 0 s, got 0.5"),
        (
            ([[0, 0, 1], [1, 0, 1], [2, 0, 1]], [0.0, 1.0, 1.0]),
            "waypoint spline times must increase by at least 0.001 s; waypoint 2 at 1 s "
            "follows 1 s",
        ),
        (
            ([[0, 0, 1], [1, 0, 1]], [0.0, 1.0], [0.0, math.nan]),
            "waypoint spline yaws must be finite; waypoint 1 is nan",
        ),
    ],
)
def test_bad_spline_arguments(args: tuple[Any, ...], message: str) -> None:
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        WaypointSpline(*args)


# ------------------------------------------------------------------------ feasibility


def test_feasibility_flags_only_the_too_fast_segment() -> None:
    # Segment 2 covers 2 m in 1 s (peak 2.16 m/s); its neighbours, 0.5 m in 2 s, peak at
    # 1.69 m/s because the spline carries speed across the knots.
    points: list[list[float]] = [
        [0, 0, 1],
        [0.5, 0, 1],
        [1, 0, 1],
        [3, 0, 1],
        [3.5, 0, 1],
        [4, 0, 1],
    ]
    spline = WaypointSpline(points, [0, 2, 4, 5, 7, 9])
    violations = check_feasibility(spline, v_max=2.0, a_max=10.0)
    assert [(v.segment, v.limit) for v in violations] == [(2, "speed")]
    (v,) = violations
    assert v.value == pytest.approx(2.1617, abs=1e-3) and v.allowed == 2.0
    assert v.t == pytest.approx(4.5)  # symmetric segment: the peak is in its middle
    assert v.message == (
        "segment 2 (waypoints 2→3, t=4.00–5.00 s): speed 2.16 m/s exceeds the limit "
        "2.00 m/s (worst at t=4.50 s)"
    )


def test_feasibility_passes_a_gentle_spline() -> None:
    points: list[list[float]] = [[0, 0, 1], [1, 0, 1.5], [1, 1, 1.2], [0, 0, 1]]
    assert check_feasibility(WaypointSpline.from_speed(points, cruise_speed=0.5)) == []


def test_feasibility_flags_tilt_for_a_tight_fast_circle() -> None:
    r, period, g = 0.3, 1.2, 9.8
    w = 2 * math.pi / period
    circle = Circle(radius=r, period=period, laps=2)
    violations = check_feasibility(circle, v_max=10.0, a_max=20.0, g=g)
    assert [(v.segment, v.limit) for v in violations] == [(0, "tilt")]
    # The thrust must tilt by atan(Rω² / g) all the way round.
    assert violations[0].value == pytest.approx(math.atan2(r * w**2, g), rel=1e-12)
    assert violations[0].message.startswith(
        "segment 0 (whole trajectory, t=0.00–2.40 s): tilt 40.0° exceeds the limit 30.0°"
    )
    # One violation per limit, the worst: speed is Rω everywhere on a circle.
    (speed,) = [v for v in check_feasibility(circle, v_max=1.0) if v.limit == "speed"]
    assert speed.value == pytest.approx(r * w, rel=1e-12)
    assert check_feasibility(Circle(radius=0.5, period=10.0)) == []


class _Dive:
    """A plugin-style trajectory that only satisfies the protocol: it falls faster than g."""

    duration = 2.0

    def sample(self, t: npt.ArrayLike) -> npt.NDArray[np.float64]:
        times = np.asarray(t, dtype=np.float64).reshape(-1)
        rows = np.zeros((times.shape[0], layout.REF_SIZE))
        rows[:, 2] = 10.0 - 5.5 * times**2
        rows[:, 5] = -11.0 * times
        rows[:, 8] = -11.0
        return rows

    def initial_state(self) -> npt.NDArray[np.float64]:
        return np.zeros(layout.STATE_SIZE)


def test_feasibility_treats_falling_faster_than_gravity_as_infeasible() -> None:
    dive = _Dive()
    assert isinstance(dive, Trajectory)
    violations = check_feasibility(dive, v_max=100.0, a_max=100.0)
    assert [v.limit for v in violations] == ["tilt"]
    assert violations[0].value == pytest.approx(math.pi)  # thrust would point straight down
    assert "free fall" in violations[0].message


def test_violation_is_a_frozen_record() -> None:
    v = Violation(segment=0, limit="speed", value=3.0, allowed=2.0, t=1.0, t_start=0.0, t_end=2.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        v.value = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"v_max": 0.0}, "feasibility v_max must be in (0, 100] m/s, got 0"),
        ({"a_max": math.nan}, "feasibility a_max must be in (0, 100] m/s², got nan"),
        ({"tilt_max_rad": 2.0}, "feasibility tilt_max_rad must be in (0, π/2) rad, got 2"),
        ({"g": -9.8}, "feasibility g must be in (0, 100] m/s², got -9.8"),
        (
            {"samples_per_second": 0.5},
            "feasibility samples_per_second must be in [1, 10000] 1/s, got 0.5",
        ),
    ],
)
def test_bad_feasibility_limits(params: dict[str, float], message: str) -> None:
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        check_feasibility(Hover(), **params)


# ---------------------------------------------------------------------- waypoint text

_TOML = """
[[waypoint]]
t = 0
x = 0.0
y = 0.0
z = 1.0
yaw_deg = 0

[[waypoint]]
t = 2.5
x = 1.0
y = 0.5
z = 1.5
yaw_deg = 90
"""
_JSON = (
    '{"waypoints": [{"t": 0, "x": 0.0, "y": 0.0, "z": 1.0, "yaw_deg": 0},'
    ' {"t": 2.5, "x": 1.0, "y": 0.5, "z": 1.5, "yaw_deg": 90}]}'
)
_CSV = "# a comment\nt, x, y, z, yaw_deg\n0, 0, 0, 1, 0\n\n2.5, 1, 0.5, 1.5, 90\n"


@pytest.mark.parametrize(("fmt", "text"), [("toml", _TOML), ("json", _JSON), ("csv", _CSV)])
def test_parse_waypoints(fmt: Any, text: str) -> None:
    spline = parse_waypoints(text, fmt=fmt)
    np.testing.assert_array_equal(spline.points, [[0, 0, 1], [1, 0.5, 1.5]])
    np.testing.assert_array_equal(spline.knots, [0.0, 2.5])
    np.testing.assert_allclose(spline.yaws, [0.0, math.pi / 2])


def test_yaw_is_optional_for_all_waypoints_together() -> None:
    spline = parse_waypoints("t,x,y,z\n0,0,0,1\n1,1,0,1\n", fmt="csv")
    assert not spline.yaws.any()


def _toml(*waypoints: str) -> str:
    return "\n".join(f"[[waypoint]]\n{w}" for w in waypoints)


@pytest.mark.parametrize(
    ("fmt", "text", "message"),
    [
        (
            "toml",
            _toml(
                "t=0\nx=0\ny=0\nz=1",
                "t=1.0\nx=1\ny=0\nz=1",
                "t=2\nx=1\ny=0\nz=1",
                "t=0.5\nx=0\ny=0\nz=1",
            ),
            "waypoint 3: t must be greater than the previous waypoint's 2.0 s, got 0.5",
        ),
        (
            "toml",
            _toml("t=0\nx=0\ny=0\nz=1", "t=1.0\nx=1\ny=0\nz=1", "t=1.0\nx=1\ny=0\nz=1"),
            "waypoint 2: t must be greater than the previous waypoint's 1.0 s, got 1.0",
        ),
        (
            "toml",
            _toml("t=0\nx=0\ny=0\nz=1", "t=1\nx=1\ny=0"),
            "waypoint 1: missing field 'z'",
        ),
        ("toml", _toml("t=0\nx=0\ny=0\nz=1"), "waypoints: need at least 2, got 1"),
        ("toml", "", "waypoints: need at least 2, got 0"),
        (
            "toml",
            "[[waypoint]]\nt = 0\nx = \n",
            "waypoints: not valid TOML (line 3: Invalid value)",
        ),
        (
            "toml",
            "[[waypoints]]\nt = 0\n",
            "waypoints: unknown TOML key 'waypoints'; expected [[waypoint]] tables",
        ),
        (
            "toml",
            _toml("t=0\nx=0\ny=0\nz=1\nyaw=3", "t=1\nx=1\ny=0\nz=1"),
            "waypoint 0: unknown field 'yaw'; allowed: t, x, y, z, yaw_deg",
        ),
        (
            "toml",
            _toml("t=1\nx=0\ny=0\nz=1", "t=2\nx=1\ny=0\nz=1"),
            "waypoint 0: t must be 0 s (the first waypoint starts the trajectory), got 1.0",
        ),
        (
            "toml",
            _toml("t=0\nx=0\ny=0\nz=1", "t=1\nx='a'\ny=0\nz=1"),
            "waypoint 1: x must be a finite number in [-1000, 1000] m, got 'a'",
        ),
        (
            "toml",
            _toml("t=0\nx=0\ny=0\nz=1", "t=1\nx=true\ny=0\nz=1"),
            "waypoint 1: x must be a finite number in [-1000, 1000] m, got True",
        ),
        (
            "toml",
            _toml("t=0\nx=0\ny=0\nz=1", "t=1\nx=nan\ny=0\nz=1"),
            "waypoint 1: x must be a finite number in [-1000, 1000] m, got nan",
        ),
        (
            "toml",
            _toml("t=0\nx=0\ny=0\nz=1\nyaw_deg=0", "t=1\nx=1\ny=0\nz=1"),
            "waypoint 1: missing field 'yaw_deg' (give it for every waypoint or none)",
        ),
        (
            "toml",
            _toml("t=0\nx=0\ny=0\nz=1", "t=0.0001\nx=1\ny=0\nz=1"),
            "waypoint 1: t must be at least 0.001 s after the previous waypoint's 0.0 s, "
            "got 0.0001",
        ),
        (
            "json",
            '{"waypoints": [\n{"t": 0, "x": 0, "y": 0, "z": 1}\n{"t": 1}]}',
            "waypoints: not valid JSON (line 3: Expecting ',' delimiter)",
        ),
        ("json", '[{"t": 0}]', 'waypoints: JSON must be an object {"waypoints": [...]}'),
        (
            "json",
            '{"waypoints": [{"t": 0, "x": 0, "y": 0, "z": 1}, {"t": 1, "x": 0, "y": 0}]}',
            "waypoint 1: missing field 'z'",
        ),
        (
            "json",
            '{"waypoints": [{"t": 0, "x": 0, "y": 0, "z": 1}, 5]}',
            "waypoint 1: must be a table with fields t, x, y, z, yaw_deg",
        ),
        (
            "json",
            '{"waypoints": [{"t": 0, "x": 0, "y": 0, "z": 1}, {"t": 1, "x": NaN, "y": 0, "z": 1}]}',
            "waypoint 1: x must be a finite number in [-1000, 1000] m, got nan",
        ),
        (
            "csv",
            "t,x,y,zz\n0,0,0,1\n",
            "waypoints: unknown CSV column 'zz'; allowed: t, x, y, z, yaw_deg "
            "(header t,x,y,z[,yaw_deg])",
        ),
        (
            "csv",
            "t,x,y\n0,0,0\n",
            "waypoints: CSV header is missing column 'z' (t,x,y,z[,yaw_deg])",
        ),
        (
            "csv",
            "t,x,y,z\n0,0,0,1\n1,0,0\n",
            "waypoint 1: expected 4 values (t,x,y,z) on line 3, got 3",
        ),
        ("csv", "t,x,y,z\n0,0,0,1\n1,abc,0,1\n", "waypoint 1: x must be a number, got 'abc'"),
        ("csv", "t,x,y,z\n0,0,0,1\n1,,0,1\n", "waypoint 1: missing field 'x'"),
        ("csv", "t,x,y,z\n0,0,0,1\n", "waypoints: need at least 2, got 1"),
        ("yaml", "", "waypoints: unknown format 'yaml'; choose from csv, json, toml"),
    ],
)
def test_waypoint_parse_errors(fmt: Any, text: str, message: str) -> None:
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        parse_waypoints(text, fmt=fmt)


@settings(max_examples=25, deadline=None)
@given(data=st.data(), fmt=st.sampled_from(["toml", "json", "csv"]))
def test_waypoint_text_round_trips(data: st.DataObject, fmt: Any) -> None:
    spline = _random_spline(data)
    text = format_waypoints(spline, fmt)
    again = parse_waypoints(text, fmt=fmt)
    np.testing.assert_array_equal(again.knots, spline.knots)
    np.testing.assert_array_equal(again.points, spline.points)
    np.testing.assert_allclose(again.yaws, spline.yaws, rtol=0, atol=1e-13)
    assert format_waypoints(again, fmt).count("\n") == text.count("\n")


# --------------------------------------------------------------------------- registry


def test_registry_names_and_construction() -> None:
    assert set(GENERATORS) == {"hover", "step", "circle", "helix", "figure8", "fig7", "ident"}
    circle = make_trajectory("circle", center=[1, 2, 3], radius=1.0)
    assert isinstance(circle, Circle) and circle.center == (1.0, 2.0, 3.0)
    assert make_trajectory("fig7") == Fig7Tour()


def test_registry_errors() -> None:
    with pytest.raises(
        ValueError,
        match=r"^trajectory: unknown name 'x'; choose from circle, fig7, figure8, helix, "
        r"hover, ident, step$",
    ):
        make_trajectory("x")
    with pytest.raises(
        ValueError,
        match=r"^circle: unknown parameter 'radiuss'; allowed: center, laps, period, radius, "
        r"yaw$",
    ):
        make_trajectory("circle", radiuss=1.0)
    with pytest.raises(ValueError, match=r"^helix radius must be in \(0, 50\] m, got -2$"):
        make_trajectory("helix", radius=-2)

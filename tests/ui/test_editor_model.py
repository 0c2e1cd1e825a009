"""The editor's plan: edits, undo/redo, fence refusals and the core's feasibility verdict."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.core.trajectories import Circle, WaypointSpline, format_waypoints, parse_waypoints
from gcs.ui._editor_model import EditRefused, Fence, History, WaypointPlan

FENCE = Fence()
coord = st.floats(-3.0, 3.0, allow_nan=False)
height = st.floats(0.0, 3.0, allow_nan=False)
point = st.tuples(coord, coord, height)


def plan_of(points: list[tuple[float, float, float]]) -> WaypointPlan:
    plan = WaypointPlan((), (), ())
    for p in points:
        plan = plan.add(p, FENCE, cruise_speed=0.5)
    return plan


def test_add_times_each_leg_for_the_cruise_speed() -> None:
    plan = plan_of([(0.0, 0.0, 1.0), (1.0, 0.0, 1.0), (1.0, 2.0, 1.0)])
    # A rest-to-rest quintic peaks at 1.875 x its mean speed: 1 m at 0.5 m/s peak -> 3.75 s.
    assert plan.segment_s == pytest.approx((3.75, 7.5))
    assert plan.times.tolist() == pytest.approx([0.0, 3.75, 11.25])
    spline = plan_of([(0.0, 0.0, 1.0), (1.0, 0.0, 1.0)]).spline()  # one rest-to-rest leg
    v = spline.sample(np.linspace(0, spline.duration, 2001))[:, 3:6]
    assert np.linalg.norm(v, axis=1).max() == pytest.approx(0.5, rel=0.02)


def test_insert_splits_the_segment_at_its_midpoint_and_halves_its_time() -> None:
    plan = plan_of([(0.0, 0.0, 1.0), (2.0, 0.0, 1.0)]).insert(0)
    assert plan.points[1] == (1.0, 0.0, 1.0)
    assert plan.segment_s == pytest.approx((3.75, 3.75))


def test_delete_merges_the_two_segments() -> None:
    plan = plan_of([(0.0, 0.0, 1.0), (1.0, 0.0, 1.0), (2.0, 0.0, 1.0)])
    merged = plan.delete(1)
    assert merged.points == ((0.0, 0.0, 1.0), (2.0, 0.0, 1.0))
    assert merged.duration == pytest.approx(plan.duration)


@pytest.mark.parametrize(
    ("p", "message"),
    [
        ((4.0, 0.0, 1.0), "x = 4.00 m is outside the geofence [-3, 3] m"),
        ((0.0, -3.5, 1.0), "y = -3.50 m is outside the geofence [-3, 3] m"),
        ((0.0, 0.0, -0.1), "z = -0.10 m is outside the geofence [0, 3] m"),
        ((0.0, 0.0, math.nan), "z must be a finite number"),
    ],
)
def test_points_outside_the_fence_are_refused_by_axis(
    p: tuple[float, float, float], message: str
) -> None:
    plan = plan_of([(0.0, 0.0, 1.0), (1.0, 0.0, 1.0)])
    with pytest.raises(EditRefused, match=message.replace("[", r"\[").replace("]", r"\]")):
        plan.move(1, p, FENCE)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda p: p.set_segment_time(0, 0.05), r"segment 0 time must be in \[0.2, 600\] s"),
        (lambda p: p.set_segment_time(5, 1.0), r"waypoint index must be in \[0, 0\]"),
        (lambda p: p.set_yaw(0, 720.0), r"yaw of waypoint 0 must be in \[-360, 360\] deg"),
        (lambda p: p.retime(0.0), r"cruise speed must be in \(0, 5\] m/s"),
        (lambda p: p.delete(7), r"waypoint index must be in \[0, 1\]"),
    ],
)
def test_bad_edits_name_the_field_and_range(edit: object, message: str) -> None:
    plan = plan_of([(0.0, 0.0, 1.0), (1.0, 0.0, 1.0)])
    with pytest.raises(EditRefused, match=message):
        edit(plan)  # type: ignore[operator]


@settings(max_examples=60)
@given(st.lists(point, min_size=2, max_size=8), st.data())
def test_edits_keep_one_time_per_segment_and_positive_times(
    points: list[tuple[float, float, float]], data: st.DataObject
) -> None:
    plan = plan_of(points)
    for _ in range(6):
        op = data.draw(st.sampled_from(["add", "insert", "delete", "swap", "move"]))
        try:
            if op == "add":
                plan = plan.add(data.draw(point), FENCE, cruise_speed=1.0)
            elif op == "insert":
                plan = plan.insert(data.draw(st.integers(0, plan.count - 2)))
            elif op == "delete" and plan.count > 2:
                plan = plan.delete(data.draw(st.integers(0, plan.count - 1)))
            elif op == "swap":
                i, j = (
                    data.draw(st.integers(0, plan.count - 1)),
                    data.draw(st.integers(0, plan.count - 1)),
                )
                plan = plan.swap(i, j)
            elif op == "move":
                plan = plan.move(data.draw(st.integers(0, plan.count - 1)), data.draw(point), FENCE)
        except EditRefused:
            continue  # a refused edit leaves the plan as it was
        assert len(plan.segment_s) == plan.count - 1 == len(plan.yaws_deg) - 1
        assert all(s >= 0.2 - 1e-12 for s in plan.segment_s) or op == "insert"
        assert np.all(np.diff(plan.times) > 0)
        for p in plan.points:
            FENCE.check("point", p)


@settings(max_examples=40)
@given(st.lists(point, min_size=2, max_size=6), st.lists(point, min_size=1, max_size=5))
def test_undo_then_redo_walks_the_same_plans(
    start: list[tuple[float, float, float]], moves: list[tuple[float, float, float]]
) -> None:
    history = History(plan_of(start))
    seen = [history.plan]
    for k, p in enumerate(moves):
        seen.append(history.push(history.plan.move(k % history.plan.count, p, FENCE)))
    distinct = [seen[0]]
    for plan in seen[1:]:
        if plan != distinct[-1]:
            distinct.append(plan)
    for expected in reversed(distinct[:-1]):
        assert history.undo() == expected
    assert not history.can_undo
    for expected in distinct[1:]:
        assert history.redo() == expected
    with pytest.raises(EditRefused, match="nothing to redo"):
        history.redo()


def test_replace_during_a_drag_is_one_undo_step() -> None:
    history = History(plan_of([(0.0, 0.0, 1.0), (1.0, 0.0, 1.0)]))
    first = history.plan
    history.push(first.move(1, (1.0, 0.0, 1.1), FENCE))
    for z in (1.2, 1.3, 1.4):
        history.replace(history.plan.move(1, (1.0, 0.0, z), FENCE))
    assert history.plan.points[1][2] == 1.4
    assert history.undo() == first


def test_the_check_names_the_segment_that_is_too_fast() -> None:
    plan = plan_of([(0.0, 0.0, 1.0), (1.0, 0.0, 1.0), (2.5, 0.0, 1.0)]).set_segment_time(1, 0.4)
    violations = plan.check()
    # The C4 spline spreads a short leg's speed into its neighbours; the worst is on it.
    assert 1 in {v.segment for v in violations}
    worst = max(violations, key=lambda v: v.value / v.allowed)
    assert worst.segment == 1 and "segment 1 (waypoints 1→2" in worst.message


def test_plan_round_trips_through_a_waypoint_file() -> None:
    plan = plan_of([(0.0, 0.0, 1.0), (1.0, 0.5, 1.5), (0.0, 1.0, 1.0)]).set_yaw(2, 90.0)
    text = format_waypoints(plan.spline(), "toml")
    back = WaypointPlan.from_spline(parse_waypoints(text, fmt="toml"))
    assert back.points == plan.points
    assert back.segment_s == pytest.approx(plan.segment_s)
    assert back.yaws_deg == pytest.approx(plan.yaws_deg)


def test_waypoint_messages_carry_times_and_yaw_in_radians() -> None:
    plan = plan_of([(0.0, 0.0, 1.0), (1.0, 0.0, 1.0)]).set_yaw(1, 90.0)
    msgs = plan.waypoint_messages()
    assert msgs[1] == {
        "t": pytest.approx(3.75),
        "x": 1.0,
        "y": 0.0,
        "z": 1.0,
        "yaw": pytest.approx(math.pi / 2),
    }


def test_from_samples_passes_through_the_preset() -> None:
    circle = Circle(radius=0.5, period=10.0, laps=1)
    t = np.linspace(0.0, circle.duration, 9)
    plan = WaypointPlan.from_samples(circle.sample(t), t)
    assert isinstance(plan.spline(), WaypointSpline)
    assert np.allclose(np.array(plan.points), circle.sample(t)[:, 0:3])

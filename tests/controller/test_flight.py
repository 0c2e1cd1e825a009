"""The flight state machine, flown on the sim plant: every leg smooth, every refusal clear."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from gcs.controller.flight import Flight, FlightLimits, FlightState, Refused, VehicleReport
from gcs.core.controller import KernelController
from gcs.core.trajectories import Circle, Hover
from gcs.sim.plant import SimPlant

DT = 1.0 / 120.0


class Rig:
    """Flight + controller + plant, truth used as the estimate (no noise)."""

    def __init__(self, *, spool_until: float = 0.0) -> None:
        self.flight = Flight()
        self.plant = SimPlant("autopilot")
        self.plant.reset(np.zeros(12))
        self.ctrl = KernelController("smc")
        self.t = 0.0
        self.refs: list[np.ndarray] = []
        self.states: list[FlightState] = []
        self.spool_until = spool_until  # an autopilot that gives no thrust before this time
        self.vehicle: VehicleReport | None = None  # None: the sim plant, no report

    def run(self, seconds: float) -> None:
        for _ in range(round(seconds / DT)):
            est = self.plant.state.copy()
            self.flight.update(self.t, est, vehicle=self.vehicle)
            ref = self.flight.reference(self.t)
            self.refs.append(ref)
            self.states.append(self.flight.state)
            if self.flight.motors_on:
                cmd, _ = self.ctrl.step(est, ref)
            else:
                cmd = np.zeros(5)
            if self.t < self.spool_until:
                cmd = np.zeros(5)
            self.plant.step(cmd, DT)
            self.t += DT

    def time_to(self, height: float, since: float) -> float:
        """Seconds from ``since`` until the vehicle first reached ``height``."""
        for _ in range(round(10.0 / DT)):
            if self.plant.state[2] >= height:
                return self.t - since
            self.run(DT)
        return math.inf

    @property
    def est(self) -> np.ndarray:
        return self.plant.state.copy()


AIRBORNE = {FlightState.TAKEOFF, FlightState.HOVER, FlightState.TRACKING, FlightState.LANDING}


def _max_jump(
    refs: list[np.ndarray], cols: slice, states: list[FlightState] | None = None
) -> float:
    """Largest per-tick change of the reference while the motors fly it."""
    r = np.array(refs)[:, cols]
    steps = np.abs(np.diff(r, axis=0))
    if states is not None:
        flying = np.array([a in AIRBORNE and b in AIRBORNE for a, b in itertools.pairwise(states)])
        steps = steps[flying]
    return float(np.max(steps))


@pytest.mark.slow  # 19 s of pure state machine and plant, tick by tick
def test_a_whole_flight_is_smooth_and_ends_disarmed() -> None:
    rig = Rig()
    f = rig.flight
    f.arm(rig.t, rig.est)
    assert f.state == FlightState.ARMED and not f.motors_on
    f.takeoff(rig.t, rig.est, height=1.0)
    rig.run(6.0)
    assert f.state == FlightState.HOVER
    assert rig.est[2] == pytest.approx(1.0, abs=0.02)
    f.set_trajectory(Circle(laps=1))
    f.start(rig.t)
    assert f.state == FlightState.TRACKING
    rig.run(3.0)
    assert f.trajectory_progress(rig.t) > 0.0
    rig.run(12.0)
    assert f.state == FlightState.HOVER  # the circle ended, a stop leg brought it to rest
    f.land(rig.t)
    rig.run(8.0)
    assert f.state == FlightState.DISARMED
    assert rig.est[2] == pytest.approx(0.0, abs=0.01)
    # No jump anywhere: per tick, position moves < 1 cm and velocity < 2 cm/s.
    assert _max_jump(rig.refs, slice(0, 3), rig.states) < 0.01
    assert _max_jump(rig.refs, slice(3, 6), rig.states) < 0.02
    seen = [s for i, s in enumerate(rig.states) if i == 0 or rig.states[i - 1] != s]
    assert seen == [
        FlightState.TAKEOFF, FlightState.HOVER, FlightState.TRACKING, FlightState.HOVER,
        FlightState.LANDING, FlightState.DISARMED,
    ]  # fmt: skip


def test_approach_reaches_the_trajectorys_start_point_and_speed() -> None:
    rig = Rig()
    f = rig.flight
    f.arm(rig.t, rig.est)
    f.takeoff(rig.t, rig.est, height=1.0)
    rig.run(6.0)
    circle = Circle(laps=1)
    f.set_trajectory(circle)
    f.start(rig.t)
    leg_end = f._legs[1].t0
    end_row = f.reference(leg_end)
    np.testing.assert_allclose(end_row, circle.sample(0.0)[0], atol=1e-9)
    just_before = f.reference(leg_end - 1e-6)
    np.testing.assert_allclose(just_before[3:6], end_row[3:6], atol=1e-4)


def test_hold_mid_circle_stops_smoothly() -> None:
    rig = Rig()
    f = rig.flight
    f.arm(rig.t, rig.est)
    f.takeoff(rig.t, rig.est, height=1.0)
    rig.run(6.0)
    f.set_trajectory(Circle())
    f.start(rig.t)
    rig.run(6.0)
    n = len(rig.refs)
    f.hold(rig.t)
    assert f.state == FlightState.HOVER
    rig.run(4.0)
    assert _max_jump(rig.refs[n - 5 :], slice(3, 6)) < 0.02
    assert np.linalg.norm(rig.refs[-1][3:6]) == pytest.approx(0.0, abs=1e-9)


def test_estop_needs_disarm_and_reset() -> None:
    rig = Rig()
    f = rig.flight
    f.arm(rig.t, rig.est)
    f.takeoff(rig.t, rig.est, height=1.0)
    rig.run(2.0)
    f.estop(rig.t)
    assert f.state == FlightState.ESTOP and not f.motors_on
    rig.run(2.0)
    assert rig.est[2] == 0.0  # fell
    with pytest.raises(Refused, match="arm: not allowed in ESTOP"):
        f.arm(rig.t, rig.est)
    f.disarm(rig.t)
    with pytest.raises(Refused, match="needs a reset"):
        f.arm(rig.t, rig.est)
    f.reset_done(rig.est)
    f.arm(rig.t, rig.est)
    assert f.state == FlightState.ARMED


@pytest.mark.parametrize(
    ("setup", "command", "needle"),
    [
        ("disarmed", lambda f, r: f.start(r.t), "start: not allowed in DISARMED"),
        ("disarmed", lambda f, r: f.takeoff(r.t, r.est, height=1.0), "takeoff: not allowed"),
        ("armed", lambda f, r: f.takeoff(r.t, r.est, height=9.0), "height must be in [0.2, 3]"),
        ("hover", lambda f, r: f.start(r.t), "start: no trajectory loaded"),
        ("hover", lambda f, r: f.disarm(r.t), "disarm: vehicle is flying (HOVER)"),
        ("hover", lambda f, r: f.arm(r.t, r.est), "arm: not allowed in HOVER"),
        (
            "hover",
            lambda f, r: f.set_trajectory(Circle(radius=5.0, period=60.0)),
            "leaves the fence",
        ),
        ("hover", lambda f, r: f.set_trajectory(Circle(radius=2.0, period=2.0)), "speed 6.28 m/s"),
        ("tracking", lambda f, r: f.set_trajectory(Hover()), "cannot replace"),
    ],
)
def test_refusals_name_the_reason(setup: str, command, needle: str) -> None:  # type: ignore[no-untyped-def]
    rig = Rig()
    f = rig.flight
    if setup != "disarmed":
        f.arm(rig.t, rig.est)
    if setup in ("hover", "tracking"):
        f.takeoff(rig.t, rig.est, height=1.0)
        rig.run(6.0)
    if setup == "tracking":
        f.set_trajectory(Circle())
        f.start(rig.t)
    before = f.state
    with pytest.raises(Refused) as info:
        command(f, rig)
    assert needle in str(info.value)
    assert f.state == before


def test_limits_validation() -> None:
    with pytest.raises(ValueError, match="fence x must span"):
        FlightLimits(fence_min=(0.0, -3.0, 0.0), fence_max=(0.1, 3.0, 3.0))
    with pytest.raises(ValueError, match="limit max_speed"):
        FlightLimits(max_speed=0.0)


def test_a_takeoff_waits_for_a_vehicle_that_spools_up() -> None:
    # ArduPilot: no thrust for ~2.5 s after arming; the takeoff command comes 1 s after it.
    blind = Rig(spool_until=2.5)
    blind.flight.arm(0.0, blind.est)
    blind.run(1.0)
    blind.flight.takeoff(blind.t, blind.est, height=1.0)
    late = blind.time_to(0.95, 1.0)
    knows = Rig(spool_until=2.5)
    knows.vehicle = VehicleReport(armed=True)
    knows.flight.arm(0.0, knows.est)
    knows.run(1.0)
    knows.flight.takeoff(knows.t, knows.est, height=1.0, wait_for_liftoff=True)
    assert knows.flight.waiting_for_liftoff
    knows.run(1.0)
    assert knows.flight.waiting_for_liftoff  # still spooling: the climb has not started
    assert 0.05 < knows.flight.reference(knows.t)[2] < 0.15  # a slow pull, not the climb
    on_time = knows.time_to(0.95, 1.0)
    assert on_time <= 5.0
    assert late > on_time + 1.0  # the climb ran away from it, then crept after it
    knows.run(3.0)
    assert knows.flight.state == FlightState.HOVER
    assert knows.est[2] == pytest.approx(1.0, abs=0.02)


def test_the_vehicle_saying_it_is_in_the_air_starts_the_climb() -> None:
    rig = Rig(spool_until=0.5)
    rig.vehicle = VehicleReport(armed=True, landed=True)
    rig.flight.arm(0.0, rig.est)
    rig.flight.takeoff(0.0, rig.est, height=1.0, wait_for_liftoff=True)
    rig.run(0.3)
    assert rig.flight.waiting_for_liftoff
    rig.vehicle = VehicleReport(armed=True, landed=False)
    rig.run(DT)
    assert not rig.flight.waiting_for_liftoff
    leg = rig.flight._legs[-1]
    assert leg.t0 == pytest.approx(0.3, abs=2 * DT)  # the climb starts there, not at 0


def test_the_climb_starts_anyway_after_the_liftoff_timeout() -> None:
    rig = Rig(spool_until=100.0)  # never lifts
    rig.vehicle = VehicleReport(armed=True)
    rig.flight.arm(0.0, rig.est)
    rig.flight.takeoff(0.0, rig.est, height=1.0, wait_for_liftoff=True)
    rig.run(3.9)
    assert rig.flight.waiting_for_liftoff
    rig.run(0.2)
    assert not rig.flight.waiting_for_liftoff


def test_a_landing_on_a_vehicle_ends_when_its_heartbeat_says_disarmed() -> None:
    rig = Rig()
    f = rig.flight
    rig.vehicle = VehicleReport(armed=True)
    f.arm(0.0, rig.est)
    f.takeoff(0.0, rig.est, height=1.0, wait_for_liftoff=True)
    rig.run(6.0)
    assert f.state == FlightState.HOVER
    f.land(rig.t)
    rig.run(6.0)
    assert f.state == FlightState.LANDING and f.touched_down
    assert not f.motors_on  # zero thrust: what the autopilot's landing detector needs
    rig.run(2.0)
    assert f.state == FlightState.LANDING  # the vehicle is still armed: so are we
    rig.vehicle = VehicleReport(armed=False)
    rig.run(DT)
    assert f.state == FlightState.DISARMED and not f.touched_down


def test_an_operator_may_disarm_once_touched_down() -> None:
    rig = Rig()
    f = rig.flight
    rig.vehicle = VehicleReport(armed=True)
    f.arm(0.0, rig.est)
    f.takeoff(0.0, rig.est, height=0.5)
    rig.run(4.0)
    f.land(rig.t)
    with pytest.raises(Refused, match="vehicle is flying"):
        f.disarm(rig.t)
    rig.run(6.0)
    assert f.touched_down
    f.disarm(rig.t)
    assert f.state == FlightState.DISARMED


def test_the_ground_is_where_the_vehicle_armed() -> None:
    rig = Rig()
    state = np.zeros(12)
    state[2] = 0.15  # a frame whose origin is below the floor
    rig.plant.reset(state)
    f = rig.flight
    f.arm(0.0, rig.est)
    assert f.ground_z == pytest.approx(0.15)
    f.takeoff(0.0, rig.est, height=1.0)
    rig.run(6.0)
    f.land(rig.t)
    assert f.reference(rig.t + 60.0)[2] == pytest.approx(0.10)  # pressed 5 cm below it
    with pytest.raises(Refused, match="says it is in the air"):
        Flight().arm(0.0, rig.est, on_ground=False)
    high = np.zeros(12)
    high[2] = 0.5
    Flight().arm(0.0, high, on_ground=True)  # its own landed state outranks the height


def test_adopt_holds_where_the_vehicle_is_without_a_jump() -> None:
    rig = Rig()
    state = np.zeros(12)
    state[2], state[5], state[3] = 1.2, -0.2, 0.1  # found sinking and drifting
    rig.plant.reset(state)
    f = rig.flight
    f.adopt(0.0, rig.est)
    assert f.state == FlightState.HOVER and f.motors_on
    first = f.reference(0.0)
    np.testing.assert_allclose(first[0:3], [0.0, 0.0, 1.2], atol=1e-12)
    np.testing.assert_allclose(first[3:6], [0.1, 0.0, -0.2], atol=1e-12)
    rig.run(4.0)
    assert np.linalg.norm(rig.refs[-1][3:6]) == pytest.approx(0.0, abs=1e-9)
    assert abs(rig.est[2] - 1.2) < 0.2
    with pytest.raises(Refused, match="adopt: not allowed in HOVER"):
        f.adopt(rig.t, rig.est)


def _hovering_rig() -> Rig:
    rig = Rig()
    rig.flight.arm(rig.t, rig.est)
    rig.flight.takeoff(rig.t, rig.est, height=1.0)
    rig.run(6.0)
    assert rig.flight.state == FlightState.HOVER
    return rig


def test_repeat_flies_a_closed_trajectory_until_hold_without_a_jump() -> None:
    rig = _hovering_rig()
    f = rig.flight
    f.set_trajectory(Circle(radius=0.3, period=2.0, laps=1))
    f.start(rig.t, repeat=True)
    n = len(rig.refs)
    rig.run(9.0)  # an approach leg, then over three laps
    assert f.state == FlightState.TRACKING and f.repeat
    assert f.laps_flown >= 3
    # Each lap joins the next without a jump: per tick the velocity changes by no more
    # than the circle's own centripetal a = (2πR/T)²/R, times the tick.
    a = (2 * math.pi * 0.3 / 2.0) ** 2 / 0.3
    assert _max_jump(rig.refs[n:], slice(0, 3)) < 0.01
    assert _max_jump(rig.refs[n:], slice(3, 6)) < 1.05 * a * DT
    f.hold(rig.t)
    rig.run(2.0)
    assert f.state == FlightState.HOVER


def test_repeat_is_refused_for_a_trajectory_that_ends_elsewhere() -> None:
    from gcs.core.trajectories import Helix

    rig = _hovering_rig()
    f = rig.flight
    f.set_trajectory(Helix())
    with pytest.raises(Refused, match="repeat needs a closed trajectory"):
        f.start(rig.t, repeat=True)
    assert f.state == FlightState.HOVER
    f.start(rig.t)  # without repeat it flies once
    assert f.state == FlightState.TRACKING and not f.repeat


def test_resume_continues_from_where_hold_stopped_the_trajectory() -> None:
    rig = _hovering_rig()
    f = rig.flight
    circle = Circle(radius=0.3, period=4.0, laps=1)
    f.set_trajectory(circle)
    with pytest.raises(Refused, match="nothing to resume"):
        f.resume(rig.t)
    f.start(rig.t)
    into = f._legs[1].t0 + 2.0  # two seconds into the circle
    rig.run(into - rig.t)
    f.hold(rig.t)
    assert f.resume_at == pytest.approx(2.0, abs=2 * DT)
    assert f.trajectory_progress(rig.t) == pytest.approx(0.5, abs=0.01)  # held, not reset
    rig.run(3.0)
    held_at = f.resume_at
    assert held_at is not None
    f.resume(rig.t)
    assert f.state == FlightState.TRACKING and f.resume_at is None
    leg = f._legs[1]
    # The trajectory leg picks up at the held moment, so the rest of it is flown once.
    np.testing.assert_allclose(f.reference(leg.t0 + held_at), circle.sample(held_at)[0], atol=1e-9)
    n = len(rig.refs)
    rig.run(leg.t0 + circle.duration - rig.t + 0.1)
    assert f.state == FlightState.HOVER  # the rest of the circle, then a stop leg
    assert _max_jump(rig.refs[n:], slice(0, 3)) < 0.01
    f.hold(rig.t)
    assert f.resume_at is None  # a Hold in HOVER has nothing to keep


def test_land_and_a_new_trajectory_forget_the_resume_point() -> None:
    rig = _hovering_rig()
    f = rig.flight
    f.set_trajectory(Circle(radius=0.3, period=4.0, laps=1))
    f.start(rig.t)
    rig.run(4.0)
    f.hold(rig.t)
    assert f.resume_at is not None
    f.set_trajectory(Circle(radius=0.3, period=4.0, laps=2))
    assert f.resume_at is None
    f.start(rig.t)
    rig.run(4.0)
    f.hold(rig.t)
    f.land(rig.t)
    assert f.resume_at is None
    with pytest.raises(Refused, match="resume: not allowed in LANDING"):
        f.resume(rig.t)

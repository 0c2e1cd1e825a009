"""Height above the ground, not above an origin: the flight's pure rules (hand-derived)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.controller.flight import Flight, FlightLimits, FlightState, Refused, VehicleReport
from gcs.core.trajectories import Circle


def _at(z: float) -> np.ndarray:
    est = np.zeros(12)
    est[2] = z
    return est


@given(ground=st.floats(-5.0, 5.0), height=st.floats(0.2, 3.0))
@settings(max_examples=50, deadline=None)
def test_takeoff_and_fence_are_above_the_ground_recorded_at_arming(
    ground: float, height: float
) -> None:
    f = Flight()
    f.arm(0.0, _at(ground), on_ground=True)  # its own landed state: anywhere in its frame
    assert f.ground_z == ground
    assert f.fence_lo[2] == pytest.approx(ground) and f.fence_hi[2] == pytest.approx(ground + 3)
    f.takeoff(0.0, _at(ground), height=height)
    assert f.reference(60.0)[2] == pytest.approx(ground + height)
    assert f.height(_at(ground + height)) == pytest.approx(height)


def test_ground_below_and_above_the_origin_arm_take_off_and_land() -> None:
    for ground in (-0.56, 0.3):
        f = Flight()
        f.arm(0.0, _at(ground), on_ground=True)
        f.takeoff(0.0, _at(ground), height=1.0)
        assert f.reference(60.0)[2] == pytest.approx(ground + 1.0)
        f.update(60.0, _at(ground + 1.0))
        assert f.state == FlightState.HOVER
        f.land(60.0)
        assert f.reference(200.0)[2] == pytest.approx(ground - 0.05)  # pressed onto it
        for k in range(100):  # low and still for TOUCHDOWN_S: landed
            f.update(200.0 + k * 0.01, _at(ground))
        assert f.state == FlightState.DISARMED


def test_without_a_landed_state_the_configured_floor_decides() -> None:
    with pytest.raises(Refused, match=r"0\.56 m from the floor \(z 0 m\)"):
        Flight().arm(0.0, _at(0.56))  # PX4 SIH on the ground, its frame's origin below
    f = Flight(FlightLimits(floor_z=0.56))
    f.arm(0.0, _at(0.6))
    assert f.ground_z == pytest.approx(0.6)  # recorded where it armed, near the floor
    with pytest.raises(Refused, match="from the floor"):
        Flight(FlightLimits(floor_z=-0.3)).arm(0.0, _at(0.3))
    with pytest.raises(ValueError, match="floor_z"):
        FlightLimits(floor_z=float("nan"))


def test_trajectories_and_the_geofence_use_the_ground() -> None:
    f = Flight()
    f.arm(0.0, _at(0.3), on_ground=True)
    f.check_trajectory(Circle(center=(0.0, 0.0, 3.2)))  # 2.9 m above the ground: inside
    with pytest.raises(Refused, match="leaves the fence"):
        f.check_trajectory(Circle(center=(0.0, 0.0, 3.4)))
    low = Flight()
    low.arm(0.0, _at(-0.56), on_ground=True)
    with pytest.raises(Refused, match="leaves the fence"):
        low.check_trajectory(Circle(center=(0.0, 0.0, 2.5)))  # 3.06 m above the ground
    low.check_trajectory(Circle(center=(0.0, 0.0, 0.4)))


def test_an_adopted_vehicle_resting_on_a_ground_above_the_assumed_one_is_down() -> None:
    """After a restart the ground was not seen (assumed at z 0); PX4 SIH's real ground was
    at 0.5 m: the landing's reference sinks below a vehicle that sits still there."""
    f = Flight()
    f.adopt(0.0, _at(1.5))
    f.land(0.0)
    end = 30.0
    assert f.reference(end)[2] == pytest.approx(-0.05)
    t = 10.0
    for _ in range(200):  # resting at 0.5 m, still, with no landed state
        f.update(t, _at(0.5), vehicle=VehicleReport(armed=True, landed=None))
        t += 0.01
    assert f.touched_down and not f.motors_on
    # On the way down (moving), no touchdown however far the reference is below.
    g = Flight()
    g.adopt(0.0, _at(1.5))
    g.land(0.0)
    moving = _at(1.0)
    moving[5] = -0.4  # vz, m/s
    for k in range(200):
        g.update(2.0 + k * 0.01, moving, vehicle=VehicleReport(armed=True, landed=None))
    assert not g.touched_down

"""Frames at the MAVLink boundary: every sign pinned once, and properties over all angles."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.core.frames import (
    body_rates_flu,
    enu_to_ned,
    euler_enu_to_ned,
    euler_ned_to_enu,
    euler_rates_from_body,
    euler_to_quat,
    ned_to_enu,
    quat_to_euler,
    wrap_angle,
)
from gcs.core.models import rotation_matrix
from gcs.vehicles._frames import (
    YAW_LEAD_MAX,
    AttitudeSigns,
    ThrustMap,
    attitude_target,
    yaw_setpoint,
)

T = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # ENU -> NED
D = np.diag([1.0, -1.0, -1.0])  # FLU -> FRD
MAP = ThrustMap(weight=4.9, hover_throttle=0.5)
TILT = math.radians(30.0)
angle = st.floats(-math.pi, math.pi)
tilt = st.floats(-1.4, 1.4)


def _target(phi: float, theta: float, psi: float, signs: AttitudeSigns | None = None) -> tuple:
    q, _thr, _ = attitude_target(
        phi, theta, psi, 4.9, thrust_map=MAP, signs=signs or AttitudeSigns(), tilt_max=TILT
    )
    return quat_to_euler(*q)


def _quat_matrix(q: tuple[float, float, float, float]) -> np.ndarray:
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


# ---- signs, one by one --------------------------------------------------------------
def test_position_and_velocity_map_east_north_up_to_north_east_down() -> None:
    assert enu_to_ned(1.0, 2.0, 3.0) == (2.0, 1.0, -3.0)
    assert ned_to_enu(2.0, 1.0, -3.0) == (1.0, 2.0, 3.0)


def test_heading_east_is_yaw_90_degrees() -> None:
    roll, pitch, yaw = _target(0.0, 0.0, 0.0)
    assert (roll, pitch) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert yaw == pytest.approx(math.pi / 2)


def test_heading_north_is_yaw_0_and_west_is_minus_90() -> None:
    assert _target(0.0, 0.0, math.pi / 2)[2] == pytest.approx(0.0, abs=1e-12)
    assert _target(0.0, 0.0, math.pi)[2] == pytest.approx(-math.pi / 2)


def test_positive_phi_is_right_wing_down_positive_roll() -> None:
    # +φ accelerates toward −y (docs/paper.md, conventions): FLU −y is FRD right, roll right.
    roll, pitch, _ = _target(0.1, 0.0, 0.0)
    assert roll == pytest.approx(0.1) and pitch == pytest.approx(0.0, abs=1e-12)


def test_positive_theta_is_nose_down_negative_pitch() -> None:
    # +θ accelerates toward +x (forward): the nose goes down, FRD pitch negative.
    roll, pitch, _ = _target(0.0, 0.1, 0.0)
    assert pitch == pytest.approx(-0.1) and roll == pytest.approx(0.0, abs=1e-12)


def test_thrust_of_positive_theta_points_east_in_ned() -> None:
    q, _, _ = attitude_target(
        0.0, 0.2, 0.0, 4.9, thrust_map=MAP, signs=AttitudeSigns(), tilt_max=TILT
    )
    up_in_ned = _quat_matrix(q) @ np.array([0.0, 0.0, -1.0])  # thrust along body −z (FRD)
    assert up_in_ned[1] > 0.15 and up_in_ned[2] < -0.9  # east, and up (negative down)


def test_mirrored_flips_roll_and_pitch_not_yaw() -> None:
    mirrored = AttitudeSigns.named("mirrored")
    assert _target(0.1, 0.05, 0.3, mirrored) == pytest.approx(_target(-0.1, -0.05, 0.3))


def test_yaw_rate_ccw_from_above_is_negative_frd_r() -> None:
    p, q, r = body_rates_flu(0.0, 0.0, 0.0, 0.0, 0.5)
    assert (p, -q, -r) == pytest.approx((0.0, 0.0, -0.5))


def test_attitude_signs_are_checked() -> None:
    with pytest.raises(ValueError, match="attitude sign roll must be 1 or -1"):
        AttitudeSigns(roll=2)
    with pytest.raises(ValueError, match="normal or mirrored"):
        AttitudeSigns.named("upside")


# ---- properties ---------------------------------------------------------------------
@settings(max_examples=200, deadline=None)
@given(angle, st.floats(-1.5, 1.5), angle)
def test_quaternion_round_trip(roll: float, pitch: float, yaw: float) -> None:
    q = euler_to_quat(roll, pitch, yaw)
    assert math.fsum(v * v for v in q) == pytest.approx(1.0)
    back = quat_to_euler(*q)
    assert _quat_matrix(euler_to_quat(*back)) == pytest.approx(_quat_matrix(q), abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(tilt, tilt, angle)
def test_euler_map_is_the_frame_rotation(phi: float, theta: float, psi: float) -> None:
    r_enu = np.asarray(rotation_matrix(phi, theta, psi))
    r_ned = _quat_matrix(euler_to_quat(*euler_enu_to_ned(phi, theta, psi)))
    assert r_ned == pytest.approx(T @ r_enu @ D, abs=1e-9)
    back_phi, back_theta, back_psi = euler_ned_to_enu(*euler_enu_to_ned(phi, theta, psi))
    assert (back_phi, back_theta) == pytest.approx((phi, theta), abs=1e-12)
    assert (math.cos(back_psi), math.sin(back_psi)) == pytest.approx(
        (math.cos(psi), math.sin(psi)), abs=1e-9
    )


@settings(max_examples=100, deadline=None)
@given(tilt, tilt, st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3))
def test_body_rates_invert(phi: float, theta: float, a: float, b: float, c: float) -> None:
    p, q, r = body_rates_flu(phi, theta, a, b, c)
    assert euler_rates_from_body(phi, theta, p, q, r) == pytest.approx((a, b, c), abs=1e-6)


anything = st.floats(allow_nan=True, allow_infinity=True)


@settings(max_examples=300, deadline=None)
@given(anything, anything, anything, anything)
def test_attitude_target_is_always_finite_unit_and_in_range(
    phi: float, theta: float, psi: float, thrust: float
) -> None:
    q, thr, fixed = attitude_target(
        phi, theta, psi, thrust, thrust_map=MAP, signs=AttitudeSigns(), tilt_max=TILT
    )
    assert all(math.isfinite(v) for v in (*q, thr))
    assert math.fsum(v * v for v in q) == pytest.approx(1.0)
    assert 0.0 <= thr <= 1.0
    roll, pitch, _ = quat_to_euler(*q)
    assert abs(roll) <= TILT + 1e-9 and abs(pitch) <= TILT + 1e-9
    finite = all(math.isfinite(v) for v in (phi, theta, psi, thrust))
    if not finite:
        assert fixed


# ---- thrust -------------------------------------------------------------------------
def test_thrust_map_hover_clamps_and_inverts() -> None:
    m = ThrustMap(weight=4.9, hover_throttle=0.36, throttle_min=0.05, throttle_max=0.9)
    assert m.to_throttle(4.9) == pytest.approx(0.36)
    assert m.to_throttle(2 * 4.9) == pytest.approx(0.72)
    assert m.to_throttle(100.0) == 0.9 and m.to_throttle(-5.0) == 0.05
    assert m.to_throttle(math.nan) == pytest.approx(0.36)
    assert m.to_newtons(m.to_throttle(3.3)) == pytest.approx(3.3)
    quad = ThrustMap(weight=4.9, hover_throttle=0.5, exponent=2.0)
    assert quad.to_throttle(4 * 4.9) == pytest.approx(1.0)
    assert quad.to_newtons(0.25) == pytest.approx(4.9 / 4)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"hover_throttle": 0.0}, "thrust hover_throttle must be in"),
        ({"exponent": 9.0}, "thrust exponent must be in"),
        ({"throttle_min": 0.8, "throttle_max": 0.5}, "must be below"),
    ],
)
def test_thrust_map_refuses_bad_calibration(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ThrustMap(**kwargs)


@given(st.floats(-1e6, 1e6))
def test_wrap_angle_lands_in_the_half_open_circle_and_keeps_the_direction(a: float) -> None:
    w = wrap_angle(a)
    assert -math.pi <= w < math.pi
    assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-9)
    assert math.sin(w) == pytest.approx(math.sin(a), abs=1e-9)


@given(
    yaw_sp=st.floats(-3.2, 3.2),
    rate=st.floats(-5.0, 5.0),
    psi=st.floats(-3.2, 3.2),
)
def test_the_yaw_setpoint_never_runs_further_than_its_lead_from_the_yaw(
    yaw_sp: float, rate: float, psi: float
) -> None:
    out = yaw_setpoint(yaw_sp, rate, 1 / 120, psi)
    assert abs(wrap_angle(out - psi)) <= YAW_LEAD_MAX + 1e-9
    assert -math.pi <= out <= math.pi


def test_the_yaw_setpoint_integrates_the_rate_within_its_lead() -> None:
    # Hand-derived: 0.1 + 1.2 rad/s x 0.1 s = 0.22 rad, 0.22 from psi 0: inside the lead.
    assert yaw_setpoint(0.1, 1.2, 0.1, 0.0) == pytest.approx(0.22)
    # A setpoint 0.5 rad ahead of the vehicle (wound up) is brought back to the lead.
    assert yaw_setpoint(0.5, 1.0, 0.01, 0.0) == pytest.approx(YAW_LEAD_MAX)
    # Across the wrap: psi 3.1, setpoint -3.1 is 0.083 rad ahead, kept.
    assert yaw_setpoint(-3.1, 0.0, 0.01, 3.1) == pytest.approx(-3.1)
    # A non-finite rate holds; a non-finite yaw bounds nothing.
    assert yaw_setpoint(0.2, math.nan, 0.01, 0.0) == pytest.approx(0.2)
    assert yaw_setpoint(1.0, 0.0, 0.01, math.nan) == pytest.approx(1.0)

"""Equation-level tests of the vehicle models, against hand-derived values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.core.models import (
    MODEL_AUTOPILOT,
    YAW_INPUT_RATE,
    YAW_INPUT_TORQUE,
    autopilot_attitude_accel,
    derivative,
    derivative_autopilot,
    derivative_full,
    derivative_identified,
    mix_forward,
    mix_inverse,
    rotation_matrix,
    thrust_direction,
)
from gcs.core.params import FullModelParams, VehicleParams
from gcs.core.vehicle_model import PAPER_MODEL

VP = VehicleParams().to_array()
FP = FullModelParams().to_array()
MP = PAPER_MODEL.to_array()  # eqs 12 and 13, the identified model's coefficients
NO_WIND = np.zeros(3)
angles = st.floats(-math.pi, math.pi, allow_nan=False)


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


@given(angles, angles, angles)
def test_rotation_is_rz_ry_rx_with_erratum_1(phi: float, theta: float, psi: float) -> None:
    expected = _rz(psi) @ _ry(theta) @ _rx(phi)
    np.testing.assert_allclose(rotation_matrix(phi, theta, psi), expected, atol=1e-12)
    np.testing.assert_allclose(thrust_direction(phi, theta, psi), expected[:, 2], atol=1e-12)


def test_printed_eq3_entry_2_2_is_wrong() -> None:
    # Eq 3 prints SψSθSφ − CφCψ; at zero angles that is −1, which no rotation has.
    assert rotation_matrix(0.0, 0.0, 0.0)[1, 1] == pytest.approx(1.0)


def _hover_state() -> np.ndarray:
    s = np.zeros(12)
    s[2] = 1.0
    return s


def test_positive_pitch_accelerates_toward_plus_x_and_roll_toward_minus_y() -> None:
    out = np.zeros(12)
    mg = 0.5 * 9.8
    s = _hover_state()
    s[7] = 0.1  # +θ
    derivative_autopilot(s, np.array([0, 0.1, 0, mg, 0]), VP, NO_WIND, 0, False, out)
    assert out[3] == pytest.approx(mg * math.sin(0.1) / 0.5)
    assert out[4] == pytest.approx(0.0, abs=1e-12)
    s = _hover_state()
    s[6] = 0.1  # +φ
    derivative_autopilot(s, np.array([0.1, 0, 0, mg, 0]), VP, NO_WIND, 0, False, out)
    assert out[4] == pytest.approx(-mg * math.sin(0.1) / 0.5)
    assert out[3] == pytest.approx(0.0, abs=1e-12)


def test_y_row_uses_sin_psi_erratum_1() -> None:
    # At ψ = 90° a pitch tilts thrust toward +y: CφSθSψ, not the printed CφSθCψ (= 0).
    dx, dy, _ = thrust_direction(0.0, 0.2, math.pi / 2)
    assert dy == pytest.approx(math.sin(0.2))
    assert dx == pytest.approx(0.0, abs=1e-12)


def test_autopilot_settles_toward_the_command_erratum_2() -> None:
    # At rest, eq 13 balances when 414.53 φ = 277.32 φd: same sign as the command.
    phi_d = 0.1
    phi_ss = 277.32 / 414.53 * phi_d
    theta_ss = 183.62 / 252.15 * phi_d
    phi_ddot, theta_ddot = autopilot_attitude_accel(phi_ss, 0.0, phi_d, theta_ss, 0.0, phi_d)
    assert phi_ddot == pytest.approx(0.0, abs=1e-12)
    assert theta_ddot == pytest.approx(0.0, abs=1e-12)
    assert phi_ss / phi_d == pytest.approx(0.669, abs=1e-3)
    assert theta_ss / phi_d == pytest.approx(0.728, abs=1e-3)
    # From level, a positive command accelerates the attitude positively.
    assert autopilot_attitude_accel(0, 0, 0.1, 0, 0, 0.1)[0] == pytest.approx(27.732)


def test_translational_drag_and_gravity() -> None:
    out = np.zeros(12)
    s = _hover_state()
    s[3:6] = (1.0, -2.0, 0.5)
    derivative_autopilot(s, np.array([0, 0, 0, 0.5 * 9.8, 0]), VP, NO_WIND, 0, False, out)
    assert out[3] == pytest.approx(-0.37 * 1.0 / 0.5)
    assert out[4] == pytest.approx(-0.37 * -2.0 / 0.5)
    assert out[5] == pytest.approx(-0.37 * 0.5 / 0.5)
    np.testing.assert_allclose(out[0:3], s[3:6])


def test_wind_is_a_world_force() -> None:
    out = np.zeros(12)
    derivative_autopilot(
        _hover_state(), np.array([0, 0, 0, 4.9, 0]), VP, np.array([0.2, -0.1, 0.0]), 0, False, out
    )
    assert out[3] == pytest.approx(0.4)
    assert out[4] == pytest.approx(-0.2)


def test_yaw_row_torque_and_rate_inputs() -> None:
    out = np.zeros(12)
    s = _hover_state()
    s[11] = 0.2
    cmd = np.array([0, 0, 0.5, 4.9, 0.01])
    derivative_autopilot(s, cmd, VP, NO_WIND, YAW_INPUT_TORQUE, False, out)
    assert out[11] == pytest.approx((0.01 - 5e-4 * 0.2) / 0.005)
    derivative_autopilot(s, cmd, VP, NO_WIND, YAW_INPUT_RATE, False, out)
    assert out[11] == pytest.approx(20.0 * (0.5 - 0.2))


def test_identified_model_eq12_at_hover_thrust() -> None:
    out = np.zeros(12)
    s = _hover_state()
    s[3], s[4] = 0.5, -0.5
    derivative_identified(s, np.array([0, 0, 0, 0.5 * 9.8, 0]), VP, MP, NO_WIND, 0, False, out)
    assert out[3] == pytest.approx(-0.37 * 0.5 + 0.16)
    assert out[4] == pytest.approx(0.18 * 0.5 - 0.28)
    s = _hover_state()
    s[6] = 0.1
    derivative_identified(s, np.array([0, 0, 0, 0.5 * 9.8, 0]), VP, MP, NO_WIND, 0, False, out)
    assert out[4] == pytest.approx(10.49 * -math.sin(0.1) - 0.28)


@given(
    st.floats(0.5, 15.0),
    st.floats(-0.3, 0.3),
    st.floats(-0.3, 0.3),
    st.floats(-0.02, 0.02),
)
def test_mixing_eq10_round_trip(u1: float, u2: float, u3: float, u4: float) -> None:
    kp, kd = FP[0], FP[1]
    w = mix_inverse(u1, u2, u3, u4, kp, kd)
    np.testing.assert_allclose(mix_forward(*w, kp, kd), (u1, u2, u3, u4), rtol=1e-9, atol=1e-12)


def test_full_model_hovers_and_saturates() -> None:
    out = np.zeros(12)
    s = _hover_state()
    derivative_full(s, np.array([0, 0, 0, 4.9, 0]), VP, FP, NO_WIND, 1, False, out)
    np.testing.assert_allclose(out, 0.0, atol=1e-9)
    # Asking for 100 N: the four rotors saturate at 838 rad/s.
    derivative_full(s, np.array([0, 0, 0, 100.0, 0]), VP, FP, NO_WIND, 1, False, out)
    max_thrust = 4 * FP[0] * 838.0**2
    assert out[5] == pytest.approx(max_thrust / 0.5 - 9.8)


def test_full_model_attitude_loop_has_unit_gain() -> None:
    out = np.zeros(12)
    s = _hover_state()
    s[6] = 0.1
    derivative_full(s, np.array([0.1, 0, 0, 4.9, 0]), VP, FP, NO_WIND, 1, False, out)
    assert out[9] == pytest.approx(0.0, abs=1e-9)


def test_ground_carries_a_resting_vehicle() -> None:
    out = np.zeros(12)
    s = np.zeros(12)
    derivative(MODEL_AUTOPILOT, s, np.array([0, 0, 0, 1.0, 0]), VP, FP, NO_WIND, 0, True, out)
    np.testing.assert_allclose(out[0:6], 0.0)
    derivative(MODEL_AUTOPILOT, s, np.array([0, 0, 0, 6.0, 0]), VP, FP, NO_WIND, 0, True, out)
    assert out[5] == pytest.approx(6.0 / 0.5 - 9.8)


@settings(max_examples=50)
@given(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0))
def test_identified_thrust_scaling_is_linear(phi: float, theta: float) -> None:
    a, b = np.zeros(12), np.zeros(12)
    s = _hover_state()
    s[6], s[7] = phi, theta
    derivative_identified(s, np.array([0, 0, 0, 4.9, 0]), VP, MP, NO_WIND, 0, False, a)
    derivative_identified(s, np.array([0, 0, 0, 9.8, 0]), VP, MP, NO_WIND, 0, False, b)
    assert b[3] - 0.16 == pytest.approx(2 * (a[3] - 0.16), abs=1e-9)

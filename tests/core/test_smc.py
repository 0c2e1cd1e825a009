"""The sliding-mode law against hand-derived values, its inversion, and its guards."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gcs.core.controller import KernelController
from gcs.core.layout import DIAG_GUARD
from gcs.core.models import thrust_direction
from gcs.core.smc import (
    SlidingModeGains,
    SmcOptions,
    attitude_from_acceleration,
    sat,
    wrap_angle,
)

M, G = 0.5, 9.8


def _est(**kw: float) -> np.ndarray:
    names = ["x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r"]
    e = np.zeros(12)
    for k, v in kw.items():
        e[names.index(k)] = v
    return e


def _ref(
    *,
    pos=(0.0, 0.0, 1.0),
    vel=(0.0, 0.0, 0.0),
    acc=(0.0, 0.0, 0.0),
    psi=0.0,
    psi_dot=0.0,
    psi_ddot=0.0,
) -> np.ndarray:
    return np.array([*pos, *vel, *acc, psi, psi_dot, psi_ddot], dtype=float)


def test_sat_is_the_papers_smoothing() -> None:
    assert sat(1.0, 0.5) == pytest.approx(1.0 / 1.5)
    assert sat(-2.0, 1e-3) == pytest.approx(-2.0 / 2.001)
    assert sat(0.0, 0.5) == 0.0


def test_thrust_eq15_by_hand() -> None:
    # z 0.1 m low, climbing at 0.05 m/s: s = 0.05 + 10(−0.1) = −0.95,
    # sat = −0.95/1.45, demand = −10·0.05 − 1·sat + g.
    c = KernelController("smc")
    cmd, diag = c.step(_est(z=0.9, vz=0.05), _ref())
    s = 0.05 + 10 * -0.1
    expected = M * (-10 * 0.05 - 1.0 * (s / (abs(s) + 0.5)) + G)
    assert diag[2] == pytest.approx(s)
    assert cmd[3] == pytest.approx(expected)


def test_roll_pitch_eqs17_18_by_hand_at_zero_yaw() -> None:
    # x 0.1 m behind, hover thrust: s_x = 0 + 2(−0.1) = −0.2; demand = −1.5·sat(−0.2)
    c = KernelController("smc")
    cmd, diag = c.step(_est(x=-0.1, z=1.0), _ref())
    sx = -0.2
    acc_x = -1.5 * sx / (abs(sx) + 0.5)
    u1 = M * G
    assert cmd[3] == pytest.approx(u1)
    assert cmd[1] == pytest.approx(math.asin(M * acc_x / u1))  # +θ pushes toward +x
    assert cmd[0] == pytest.approx(0.0, abs=1e-12)
    assert diag[12] == pytest.approx(acc_x)  # switching part
    assert diag[8] == pytest.approx(0.0)  # equivalent part


def test_y_error_commands_negative_roll() -> None:
    c = KernelController("smc")
    cmd, _ = c.step(_est(y=-0.1, z=1.0), _ref())
    assert cmd[0] < 0.0  # −φ accelerates toward +y


@pytest.mark.parametrize(
    ("mode", "expected"), [("off", 0.0), ("per_mass", 0.37 * 0.4 / M), ("printed", 0.37 * 0.4)]
)
def test_xy_drag_readings_erratum_3(mode: str, expected: float) -> None:
    c = KernelController("smc", options=SmcOptions(xy_drag=mode))  # type: ignore[arg-type]
    # Moving at the reference velocity, on the reference: only the drag term remains.
    _, diag = c.step(_est(z=1.0, vx=0.4), _ref(vel=(0.4, 0.0, 0.0)))
    assert diag[8] == pytest.approx(expected)


def test_z_drag_option_erratum_4() -> None:
    off = KernelController("smc")
    on = KernelController("smc", options=SmcOptions(z_drag=True))
    e, r = _est(z=1.0, vz=0.3), _ref(vel=(0.0, 0.0, 0.3))
    assert on.step(e, r)[0][3] - off.step(e, r)[0][3] == pytest.approx(M * 0.37 * 0.3 / M)


def test_thrust_is_clipped_before_eqs_17_18() -> None:
    # The switching part is bounded by σ; a large *velocity* error drives λ·dz̃/dt.
    c = KernelController("smc")
    cmd, _ = c.step(_est(z=1.0, vz=-5.0, x=-0.1), _ref())
    assert cmd[3] == pytest.approx(2.5 * M * G)
    sx = -0.2
    acc_x = -1.5 * sx / (abs(sx) + 0.5)
    assert cmd[1] == pytest.approx(math.asin(M * acc_x / (2.5 * M * G)))
    cmd, _ = c.step(_est(z=1.0, vz=5.0), _ref())
    assert cmd[3] == pytest.approx(0.1 * M * G)


def test_tilt_limit() -> None:
    c = KernelController("smc", options=SmcOptions(tilt_max_deg=25.0))
    cmd, _ = c.step(_est(vx=-5.0, vy=4.0, z=1.0), _ref())
    assert abs(cmd[0]) == pytest.approx(math.radians(25.0))
    assert abs(cmd[1]) == pytest.approx(math.radians(25.0))


def test_yaw_error_is_wrapped_and_eq16() -> None:
    c = KernelController("smc")
    cmd, diag = c.step(_est(z=1.0, psi=3.1), _ref(psi=-3.1))
    e = 3.1 - (-3.1) - 2 * math.pi  # −0.083 rad, not +6.2
    s = 2.0 * e
    assert diag[3] == pytest.approx(s)
    assert cmd[4] == pytest.approx(0.005 * (-1.5 * s / (abs(s) + 0.5)))
    assert cmd[2] == pytest.approx(-2.0 * e)
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)


tilt = st.floats(-math.radians(29), math.radians(29))


@given(tilt, tilt, st.floats(-math.pi, math.pi), st.floats(2.0, 12.0))
def test_exact_inversion_recovers_the_attitude(
    phi: float, theta: float, psi: float, u1: float
) -> None:
    dx, dy, _ = thrust_direction(phi, theta, psi)
    phi_d, theta_d = attitude_from_acceleration(
        dx * u1 / M, dy * u1 / M, u1, psi, M, math.radians(30)
    )
    assert phi_d == pytest.approx(phi, abs=1e-9)
    assert theta_d == pytest.approx(theta, abs=1e-9)


def test_printed_eqs_19_20_are_singular_at_zero_yaw() -> None:
    # θd of eq 20 divides by sin ψ: at ψ = 0 it is undefined, the inversion is not.
    phi_d, theta_d = attitude_from_acceleration(1.0, 0.0, M * G, 0.0, M, math.radians(30))
    assert math.isfinite(theta_d) and theta_d > 0 and phi_d == 0.0


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@given(
    st.lists(finite, min_size=12, max_size=12),
    st.lists(finite, min_size=12, max_size=12),
    st.sampled_from(["smc", "smc-pid", "pid"]),
)
def test_no_finite_input_gives_a_non_finite_command(
    est: list[float], ref: list[float], name: str
) -> None:
    c = KernelController(name)  # type: ignore[arg-type]
    cmd, diag = c.step(np.array(est), np.array(ref))
    assert np.all(np.isfinite(cmd))
    assert np.all(np.isfinite(diag))
    assert abs(cmd[0]) <= math.radians(30) + 1e-12
    assert abs(cmd[1]) <= math.radians(30) + 1e-12


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_estimate_gives_level_hover_command(bad: float) -> None:
    c = KernelController("smc")
    cmd, diag = c.step(_est(z=bad), _ref())
    np.testing.assert_allclose(cmd, [0.0, 0.0, 0.0, M * G, 0.0])
    assert diag[DIAG_GUARD] == 1.0


@pytest.mark.parametrize(
    ("changes", "needle"),
    [
        ({"lambda_x": 0.0}, "gain lambda_x must be in (0, 1000]"),
        ({"lambda_z": -1.0}, "gain lambda_z"),
        ({"sigma_psi": -0.1}, "gain sigma_psi must be in [0, 1000]"),
        ({"epsilon": 0.0}, "gain epsilon must be in (0, 100]"),
        ({"sigma_x": math.nan}, "gain sigma_x"),
        ({"lambda_y": math.inf}, "gain lambda_y"),
        ({"k1": 1.0}, "gain 'k1' is unknown"),
    ],
)
def test_gain_validation_names_the_gain(changes: dict[str, float], needle: str) -> None:
    with pytest.raises(ValueError) as info:
        SlidingModeGains().replace(changes)
    assert needle in str(info.value)


def test_gain_replace_is_all_or_nothing() -> None:
    g = SlidingModeGains()
    with pytest.raises(ValueError):
        g.replace({"lambda_x": 3.0, "epsilon": -1.0})
    assert g.lambda_x == 2.0
    assert g.replace({"lambda_x": 3.0, "sigma_x": 0.0}).as_dict()["lambda_x"] == 3.0


def test_table_i_gains() -> None:
    table = SlidingModeGains().as_dict()
    assert {k: table[k] for k in SlidingModeGains.names()[:9]} == {
        "lambda_x": 2.0,
        "lambda_y": 2.0,
        "lambda_z": 10.0,
        "lambda_psi": 2.0,
        "sigma_x": 1.5,
        "sigma_y": 1.5,
        "sigma_z": 1.0,
        "sigma_psi": 1.5,
        "epsilon": 0.5,
    }


def test_option_validation() -> None:
    with pytest.raises(ValueError, match="xy_drag must be one of off, per_mass, printed"):
        SmcOptions(xy_drag="twice")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="tilt_max_deg"):
        SmcOptions(tilt_max_deg=90.0)
    with pytest.raises(ValueError, match="thrust_max"):
        SmcOptions(thrust_max=0.5)

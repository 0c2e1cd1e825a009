"""The gains' flight envelope, against hand-derived bounds."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gcs.core.envelope import GainEnvelope, check_envelope, envelope_violations
from gcs.core.settings import GAIN_LIMITS, ControllerSettings

BASE = ControllerSettings()


def _broken(controller: str = "smc", **changes: float) -> dict[str, tuple[float, str]]:
    return envelope_violations(BASE.apply(changes), controller=controller, rate_hz=120.0)


def test_the_default_gains_fly_under_every_built_in_law() -> None:
    for law in ("smc", "smc-pid", "pid"):
        assert _broken(law) == {}


@pytest.mark.parametrize("value", [0.0, 1e-320, 5e-324])
def test_zero_or_subnormal_removes_control(value: float) -> None:
    why = _broken(sigma_x=value)["sigma_x"][1]
    assert why == f"sigma_x={value:g} removes control of x in flight"
    assert "removes control of z" in _broken("pid", kp_z=value)["kp_z"][1]
    assert "removes control of x" in _broken("pid", kp_xy=value)["kp_xy"][1]


def test_the_reaching_floor_is_twice_the_disturbance() -> None:
    assert "sigma_z" not in _broken(sigma_z=0.6)  # 2 x 0.3 m/s²
    why = _broken(sigma_z=0.59)["sigma_z"][1]
    assert "below the flight envelope's 0.6 m/s²" in why and "disturbance bound 0.3" in why


def test_the_ultimate_error_bound_is_eps_d_over_lambda_sigma_minus_d() -> None:
    # x: eps D / (lambda (sigma - D)) = 0.5 * 0.3 / (lambda * 1.2) <= 0.13  <=>  lambda >= 0.9615
    assert "error_x" not in _broken(lambda_x=0.97)
    how_far, why = _broken(lambda_x=0.95)["error_x"]
    assert how_far == pytest.approx(0.5 * 0.3 / (0.95 * 1.2) / 0.13)
    assert "settle 0.132 m off" in why and "lambda_x=0.95" in why
    # epsilon <= 0.13 * 2 * 1.2 / 0.3 = 1.04 on x and y; z and psi have more room.
    assert set(_broken(epsilon=1.05)) == {"error_x", "error_y", "error_psi"}
    assert _broken(epsilon=1.03) == {}


def test_a_thin_layer_chatters() -> None:
    # sigma / eps <= 120 / 4 = 30 1/s: with sigma_x = 1.5, eps >= 0.05.
    assert _broken(epsilon=0.051) == {}
    assert "layer_x" in _broken(epsilon=0.049) and "chatter" in _broken(epsilon=0.049)["layer_x"][1]


def test_pid_floor_and_damping() -> None:
    assert "kp_z" in _broken("pid", kp_z=2.0)  # below D / e = 0.3 / 0.13 = 2.31
    assert "damping_z" in _broken("pid", kd_z=0.2, kp_z=4.0)  # 0.2 / 4 = 0.05 < 0.3
    assert "kp_z" not in _broken("smc", kp_z=0.0)  # smc flies z with its sliding surface
    assert set(_broken("smc-pid", sigma_z=0.0, kp_z=0.0)) == {"kp_z"}


def test_a_change_may_leave_a_broken_condition_no_worse() -> None:
    low = BASE.apply({"lambda_x": 0.5})  # set on the ground, outside the envelope
    check_envelope(low, low.apply({"lambda_x": 0.8}), controller="smc", rate_hz=120.0)
    check_envelope(low, low.apply({"sigma_y": 2.0}), controller="smc", rate_hz=120.0)
    with pytest.raises(ValueError, match=r"^gains: lambda_x=0.4, .*refused while airborne$"):
        check_envelope(low, low.apply({"lambda_x": 0.4}), controller="smc", rate_hz=120.0)


@given(
    st.sampled_from(sorted(n for n in GAIN_LIMITS if not n.startswith("k"))),
    st.floats(min_value=0.0, max_value=40.0),
)
def test_whatever_it_refuses_it_names_in_one_line(name: str, value: float) -> None:
    lo, hi = GAIN_LIMITS[name]
    value = min(max(value, lo), hi)
    new = BASE.apply({name: value})
    try:
        check_envelope(BASE, new, controller="smc", rate_hz=120.0)
    except ValueError as exc:
        text = str(exc)
        assert "\n" not in text and text.startswith("gains: ")
        assert "flight envelope" in text or "removes control" in text
    else:
        assert envelope_violations(new, controller="smc", rate_hz=120.0) == {}


def test_envelope_settings_are_checked() -> None:
    with pytest.raises(ValueError, match="envelope disturbance"):
        GainEnvelope(disturbance=0.0)


def test_the_other_laws_are_checked_for_control_on_their_own_axes() -> None:
    assert _broken("stsmc") == _broken("smc-adaptive") == _broken("smc-i-pid") == {}
    assert set(_broken("stsmc", k1_z=0.0)) == {"k1_z"}
    assert set(_broken("stsmc-pid", k1_z=0.0, sigma_x=0.0)) == set()  # z is PID; no sigma
    assert "removes control" in _broken("smc-adaptive", sigma_max=0.0)["sigma_max"][1]
    assert set(_broken("smc-i", sigma_psi=0.0)) == {"sigma_psi"}

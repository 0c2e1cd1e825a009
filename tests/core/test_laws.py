"""The laws beyond the boundary layer: each one's kernel against what its argument in
docs/paper.md predicts, the autopilot compensation by hand, and the guard."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.core.controller import CONTROLLER_KINDS, KernelController
from gcs.core.law_state import LAW_STATE_SIZE, S_INTEGRAL, S_READY, S_SIGMA, S_V
from gcs.core.laws import PITCH_LEAD_S, ROLL_LEAD_S, compensate_autopilot
from gcs.core.smc import (
    ALL_GAIN_NAMES,
    GAIN_NAMES,
    LAW_GAIN_LIMITS,
    LAW_GAIN_NAMES,
    LAW_GAIN_SYMBOLS,
    SlidingModeGains,
    SmcOptions,
)
from gcs.core.smc_adaptive import adaptive_axis
from gcs.core.smc_integral import integral_axis
from gcs.core.stsmc import V_MAX, twisting_axis
from gcs.sim.settings import ControllerSettings, parse_assignments

DT = 1.0 / 120.0


def _state() -> np.ndarray:
    return np.zeros(LAW_STATE_SIZE)


# ---- smc-i -----------------------------------------------------------------------------
def test_integral_surface_by_hand() -> None:
    st_ = _state()
    st_[S_INTEGRAL] = 0.1
    s, sw, eq, out = integral_axis(0.05, -0.02, 0.3, 2.0, 2.0, 1.5, 0.5, st_, S_INTEGRAL, DT)
    assert s == pytest.approx(-0.02 + 2.0 * 0.05 + 2.0 * 0.1)  # ė + λe + λᵢ∫e
    assert sw == pytest.approx(s / (abs(s) + 0.5))
    assert eq == pytest.approx(0.3 - 2.0 * -0.02 - 2.0 * 0.05)  # q̈d − λė − λᵢe
    assert out == pytest.approx(-1.5 * sw)
    assert st_[S_INTEGRAL] == pytest.approx(0.1 + 0.05 * DT)  # inside the layer: integrates


def test_integral_holds_outside_the_layer_and_is_bounded() -> None:
    st_ = _state()
    integral_axis(0.5, 0.0, 0.0, 2.0, 2.0, 1.5, 0.5, st_, S_INTEGRAL, DT)  # |s| = 1 > ε
    assert st_[S_INTEGRAL] == 0.0
    integral_axis(0.2, -0.3, 0.0, 2.0, 2.0, 1.5, 0.5, st_, S_INTEGRAL, DT)  # λ|e| > ε/2
    assert st_[S_INTEGRAL] == 0.0
    for _ in range(100_000):  # a small error held for 800 s: the clamp |λᵢ∫e| ≤ ε holds
        integral_axis(0.1, -0.2, 0.0, 2.0, 2.0, 1.5, 0.5, st_, S_INTEGRAL, DT)
    assert st_[S_INTEGRAL] == pytest.approx(0.5 / 2.0)


def test_smc_i_removes_a_constant_disturbance_on_the_nominal_model() -> None:
    """ẍ = u + d with d = 0.4 m/s²: the classic law settles at e = s*/λ, smc-i at e = 0."""
    final = {}
    for law in ("classic", "integral"):
        x, v, st_ = 0.0, 0.0, _state()
        for _ in range(round(30.0 / DT)):
            lam_i = 2.0 if law == "integral" else 0.0
            _, _, eq, sw = integral_axis(x, v, 0.0, 2.0, lam_i, 1.5, 0.5, st_, S_INTEGRAL, DT)
            a = eq + sw + 0.4
            x, v = x + v * DT + 0.5 * a * DT * DT, v + a * DT
        final[law] = x
    # σ·sat(s*) = d: s* = εd/(σ − d) = 0.5·0.4/1.1, e = s*/λ
    assert final["classic"] == pytest.approx(0.5 * 0.4 / 1.1 / 2.0, rel=1e-3)
    assert abs(final["integral"]) < 1e-6


# ---- stsmc -----------------------------------------------------------------------------
def test_super_twisting_by_hand() -> None:
    st_ = _state()
    st_[S_V + 1] = 0.2
    s, root, eq, w = twisting_axis(0.1, 0.05, 0.3, 2.0, 1.0, 0.3, st_, S_V + 1, DT)
    assert s == pytest.approx(0.25)
    assert root == pytest.approx(0.5)
    assert eq == pytest.approx(0.3 - 2.0 * 0.05)
    assert w == pytest.approx(-1.0 * 0.5 + 0.2)
    assert st_[S_V + 1] == pytest.approx(0.2 - 0.3 * DT)


def test_super_twisting_converges_in_finite_time() -> None:
    """ṡ = w + d, d constant (the nominal model on the surface): s and v + d reach zero
    in finite time, where an exponential law is still at a fraction of its start."""
    dt, d = 1e-4, 0.5
    s, st_ = 1.0, _state()
    reached = None
    for k in range(round(10.0 / dt)):
        _, _, _, w = twisting_axis(0.0, s, 0.0, 0.0, 1.5, 1.1, st_, S_V, dt)
        s += (w + d) * dt
        if reached is None and abs(s) < 1e-6 and abs(st_[S_V] + d) < 1e-3:
            reached = k * dt
    assert reached is not None and reached < 6.0
    assert abs(s) < 1e-6  # and it stays there (a band of O(dt²), not a slow decay)
    assert abs(st_[S_V] + d) < 1e-3  # v has learnt the disturbance


def test_super_twisting_v_is_bounded() -> None:
    st_ = _state()
    for _ in range(10_000):
        twisting_axis(0.0, 1.0, 0.0, 0.0, 1.0, 50.0, st_, S_V, DT)
    assert st_[S_V] == -V_MAX


# ---- smc-adaptive ----------------------------------------------------------------------
def test_adaptive_grows_outside_the_layer_and_leaks_inside() -> None:
    st_ = _state()
    st_[S_SIGMA] = 1.5
    _, sw, _, out = adaptive_axis(
        1.0, 0.0, 0.0, 2.0, 1.5, 0.5, 2.0, 0.2, 0.5, 5.0, st_, S_SIGMA, DT
    )
    assert out == pytest.approx(-1.5 * sw)  # this tick uses the σ̂ it had
    assert st_[S_SIGMA] == pytest.approx(1.5 + 2.0 * 2.0 * DT)  # γ·|s|, |s| = 2 > ε
    st_[S_SIGMA] = 3.0
    adaptive_axis(0.0, 0.1, 0.0, 2.0, 1.5, 0.5, 2.0, 0.2, 0.5, 5.0, st_, S_SIGMA, DT)
    assert st_[S_SIGMA] == pytest.approx(3.0 - 0.2 * 1.5 * DT)  # inside: leaks toward σ


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=300),
    st.floats(0.0, 50.0),
    st.floats(0.0, 10.0),
)
def test_adaptive_sigma_stays_within_its_limits(
    errors: list[float], gamma: float, rho: float
) -> None:
    st_ = _state()
    st_[S_SIGMA] = 1.5
    for e in errors:
        adaptive_axis(e, -e, 0.0, 2.0, 1.5, 0.5, gamma, rho, 0.5, 5.0, st_, S_SIGMA, DT)
        assert 0.5 <= st_[S_SIGMA] <= 5.0


def test_adaptive_sigma_max_wins_when_the_limits_cross() -> None:
    st_ = _state()
    st_[S_SIGMA] = 1.5
    adaptive_axis(1.0, 0.0, 0.0, 2.0, 1.5, 0.5, 2.0, 0.2, 3.0, 2.0, st_, S_SIGMA, DT)
    assert st_[S_SIGMA] == 2.0


def test_adaptive_sigma_stays_put_under_mocap_noise() -> None:
    """3 mm of position noise (10× the default) keeps |s| inside the layer: σ̂ barely moves."""
    from gcs.core.estimator import MocapNoise
    from gcs.core.trajectories import Hover
    from gcs.sim.runner import Scenario, simulate

    noise = MocapNoise(position_mm=3.0, angle_mrad=3.0)
    r = simulate(Scenario(name="n", controller="smc-adaptive", trajectory=Hover(), mocap=noise))
    sat, sw = r.diagnostics[:, 4], r.diagnostics[:, 12]
    keep = np.abs(sat) > 1e-6
    sigma_hat = -sw[keep] / sat[keep]
    assert 1.5 - 1e-9 <= sigma_hat.min() and sigma_hat.max() < 1.6  # measured 1.509


# ---- autopilot compensation ------------------------------------------------------------
def _compensated(mode: str, angles: list[tuple[float, float]]) -> list[tuple[float, float]]:
    options = SmcOptions(autopilot_compensation=mode).to_array()  # type: ignore[arg-type]
    st_, out = _state(), []
    for phi, theta in angles:
        cmd = np.array([phi, theta, 0.0, 4.9, 0.0])
        compensate_autopilot(cmd, options, st_, DT)
        st_[S_READY] = 1.0  # as controller_step does after each tick
        out.append((float(cmd[0]), float(cmd[1])))
    return out


def test_dc_compensation_divides_by_eq_13s_dc_gain() -> None:
    ((phi, theta),) = _compensated("dc", [(0.1, -0.2)])
    assert phi == pytest.approx(0.1 * 414.53 / 277.32)
    assert theta == pytest.approx(-0.2 * 252.15 / 183.62)
    assert _compensated("off", [(0.1, -0.2)]) == [(0.1, -0.2)]
    ((phi, _),) = _compensated("dc", [(0.5, 0.0)])
    assert phi == pytest.approx(math.radians(30.0))  # clipped to the tilt limit again


def test_lead_compensation_steps_to_twice_and_settles_at_dc() -> None:
    out = _compensated("lead", [(0.0, 0.0)] + [(0.05, 0.05)] * 600)
    kr, kp = 277.32 / 414.53, 183.62 / 252.15
    a_r, a_p = DT / (ROLL_LEAD_S / 2 + DT), DT / (PITCH_LEAD_S / 2 + DT)
    assert out[1][0] == pytest.approx((2.0 * 0.05 - a_r * 0.05) / kr)  # T/τ·u + (1 − T/τ)·lp
    assert out[1][1] == pytest.approx((2.0 * 0.05 - a_p * 0.05) / kp)
    assert out[-1][0] == pytest.approx(0.05 / kr, rel=1e-6)
    assert out[-1][1] == pytest.approx(0.05 / kp, rel=1e-6)


# ---- gains, options, catalog, guard ----------------------------------------------------
def test_law_gains_by_name_with_symbols_and_limits() -> None:
    g = SlidingModeGains()
    assert {k: g.as_dict()[k] for k in GAIN_NAMES}["lambda_x"] == 2.0  # Table I untouched
    assert set(LAW_GAIN_NAMES) == set(LAW_GAIN_SYMBOLS) == set(LAW_GAIN_LIMITS)
    assert ALL_GAIN_NAMES == GAIN_NAMES + LAW_GAIN_NAMES
    assert g.to_array().size == len(ALL_GAIN_NAMES)
    for name in LAW_GAIN_NAMES:
        lo, hi = LAW_GAIN_LIMITS[name]
        assert lo <= getattr(g, name) <= hi, name
    assert LAW_GAIN_SYMBOLS["lambda_i_psi"] == "λiψ"


def test_law_gains_and_options_through_set() -> None:
    changes = parse_assignments(["lambda_i_x=3", "k2_y=0.5", "autopilot_compensation=lead"])
    s = ControllerSettings().apply(changes)
    assert s.gains.lambda_i_x == 3.0 and s.gains.k2_y == 0.5
    assert s.options.autopilot_compensation == "lead"
    with pytest.raises(ValueError, match="option autopilot_compensation must be one of off, dc"):
        ControllerSettings().apply({"autopilot_compensation": "full"})
    with pytest.raises(ValueError, match=r"gain k1_z must be in \[0, 1000\]"):
        SlidingModeGains(k1_z=-1.0)


def test_catalog_has_each_law_alone_and_in_the_hardware_arrangement() -> None:
    for law in ("smc-i", "stsmc", "smc-adaptive"):
        assert law in CONTROLLER_KINDS and f"{law}-pid" in CONTROLLER_KINDS
        KernelController(law).step(np.zeros(12), np.zeros(12))  # type: ignore[arg-type]


def test_select_and_reset_clear_the_laws_state() -> None:
    c = KernelController("smc-i")
    ref = np.array([0.0, 0.0, 1.0, *[0.0] * 9])
    est = ref.copy()
    est[0] = 0.05
    for _ in range(10):
        c.step(est, ref)
    assert c.kernel_args()[5][S_INTEGRAL] != 0.0
    c.select("stsmc")
    assert not np.any(c.kernel_args()[5])
    c.step(est, ref)
    c.reset()
    assert not np.any(c.kernel_args()[5])


def test_a_new_reference_clears_only_the_integral() -> None:
    c = KernelController("smc-i")
    ref = np.array([0.0, 0.0, 1.0, *[0.0] * 9])
    est = ref.copy()
    est[0] = 0.05
    for _ in range(10):
        c.step(est, ref)
    state = c.kernel_args()[5]
    assert state[S_INTEGRAL] != 0.0
    before = state.copy()
    c.new_reference()
    assert not np.any(state[S_INTEGRAL : S_INTEGRAL + 4])
    rest = np.r_[0:S_INTEGRAL, S_INTEGRAL + 4 : LAW_STATE_SIZE]
    np.testing.assert_array_equal(state[rest], before[rest])


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=150)
@given(
    st.lists(finite, min_size=12, max_size=12),
    st.lists(finite, min_size=12, max_size=12),
    st.sampled_from(sorted(CONTROLLER_KINDS)),
    st.sampled_from(["off", "dc", "lead"]),
    st.integers(1, 3),
)
def test_no_finite_input_gives_a_non_finite_command(
    est: list[float], ref: list[float], name: str, mode: str, ticks: int
) -> None:
    c = KernelController(name, options=SmcOptions(autopilot_compensation=mode))  # type: ignore[arg-type]
    for _ in range(ticks):  # the laws carry state: a bad tick must not poison the next
        cmd, diag = c.step(np.array(est), np.array(ref))
        assert np.all(np.isfinite(cmd)) and np.all(np.isfinite(diag))
        assert abs(cmd[0]) <= math.radians(30) + 1e-12
        assert abs(cmd[1]) <= math.radians(30) + 1e-12
    assert np.all(np.isfinite(c.kernel_args()[5]))

"""The online hover-thrust filter: hand-derived updates, convergence, bounds, the ground
bound, gating, and a closed loop with the paper's SMC holding a hover."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.core.hover_thrust import HoverThrustConfig, HoverThrustEstimator, VerticalAcceleration

G = 9.8
DT = 1.0 / 120.0


def test_first_update_matches_the_hand_derived_kalman_step() -> None:
    est = HoverThrustEstimator(0.5, gravity=G)
    # T = 0.5 = F, level: predicted z̈ = 0; measured +1 m/s^2 says F is smaller.
    h = -G * 1.0 * 1.0 / 0.5  # −e·g·c·(T/F)^e / F
    p, r = 0.1**2, 1.0**2
    s = h * h * p + r
    k = p * h / s
    assert est.fuse(1.0, 0.5, 1.0, DT)
    assert est.hover_throttle == pytest.approx(0.5 + k * 1.0)
    assert est.variance == pytest.approx((1.0 - k * h) * p)
    assert est.hover_throttle < 0.5


def test_predict_grows_the_variance_by_the_random_walk() -> None:
    est = HoverThrustEstimator(0.4, config=HoverThrustConfig(process_std=0.01))
    v0 = est.variance
    est.predict(2.0)
    assert est.variance == pytest.approx(v0 + 0.01**2 * 2.0)
    est.predict(math.nan)
    est.predict(-1.0)
    assert est.variance == pytest.approx(v0 + 0.01**2 * 2.0)


def _hover_samples(truth: float, throttle: float, n: int, noise: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    a = G * (throttle / truth - 1.0)
    return a + rng.normal(0.0, noise, n)


@pytest.mark.parametrize("told", [0.332, 0.406])
def test_converges_from_ten_percent_off(told: float) -> None:
    truth = 0.369
    est = HoverThrustEstimator(told, gravity=G)
    # The throttle actually flown while it learns: the values near hover a controller sends.
    rng = np.random.default_rng(1)
    for _ in range(600):
        throttle = truth * (1.0 + rng.normal(0.0, 0.03))
        accel = G * (throttle / truth - 1.0) + rng.normal(0.0, 0.5)
        est.predict(DT)
        est.fuse(accel, throttle, 1.0, DT)
    assert est.hover_throttle == pytest.approx(truth, abs=0.004)  # ~2 σ of its own std
    assert est.valid


def test_tilt_enters_the_model() -> None:
    truth, tilt = 0.4, math.cos(0.3) * math.cos(0.2)
    est = HoverThrustEstimator(0.44, gravity=G)
    for _ in range(400):
        throttle = 0.45
        est.predict(DT)
        est.fuse(G * (tilt * throttle / truth - 1.0), throttle, tilt, DT)
    assert est.hover_throttle == pytest.approx(truth, abs=1e-3)


def test_exponent_two_model() -> None:
    truth = 0.6
    est = HoverThrustEstimator(0.55, gravity=G, exponent=2.0)
    for throttle in np.linspace(0.55, 0.65, 400):
        est.predict(DT)
        est.fuse(G * ((throttle / truth) ** 2 - 1.0), float(throttle), 1.0, DT)
    assert est.hover_throttle == pytest.approx(truth, abs=1e-3)


def test_bounded_by_max_change_and_limits() -> None:
    cfg = HoverThrustConfig(max_change=0.1)
    est = HoverThrustEstimator(0.5, config=cfg)
    assert est.bounds == pytest.approx((0.45, 0.55))
    for _ in range(2000):  # data that says the truth is 0.2
        est.predict(DT)
        est.fuse(G * (0.5 / 0.2 - 1.0), 0.5, 1.0, DT)
    assert est.hover_throttle == pytest.approx(0.45)


def test_an_outlier_is_gated_out() -> None:
    est = HoverThrustEstimator(0.5)
    for _ in range(300):
        est.predict(DT)
        est.fuse(0.0, 0.5, 1.0, DT)
    before = est.hover_throttle
    assert not est.fuse(80.0, 0.5, 1.0, DT)  # a mocap glitch: 8 g
    assert est.hover_throttle == before
    assert est.rejected == 1
    assert est.test_ratio > 1.0


def test_persistent_one_sided_rejections_reopen_the_filter() -> None:
    est = HoverThrustEstimator(0.5, config=HoverThrustConfig(process_std=0.005, max_change=0.5))
    for _ in range(1200):  # converge hard on 0.5
        est.predict(DT)
        est.fuse(0.0, 0.5, 1.0, DT)
    converged = est.variance
    # A payload: from now on 0.5 gives −2 m/s^2 (the truth is 0.625).
    for _ in range(1200):
        est.predict(DT)
        est.fuse(G * (0.5 / 0.625 - 1.0), 0.5, 1.0, DT)
    assert est.hover_throttle == pytest.approx(0.625, abs=0.01)
    assert est.variance > 0.0 and converged > 0.0


def test_unusable_samples_change_nothing() -> None:
    est = HoverThrustEstimator(0.5)
    for args in [
        (math.nan, 0.5, 1.0, DT),
        (0.0, math.inf, 1.0, DT),
        (0.0, 0.0, 1.0, DT),  # no throttle: spooled down, on the ground
        (0.0, 0.5, 0.3, DT),  # tilted beyond max_tilt_rad
        (0.0, 0.5, 1.0, 0.0),
    ]:
        assert not est.fuse(*args)
    assert est.hover_throttle == 0.5
    assert est.fused == 0


def test_on_the_ground_only_raises_to_the_throttle_that_does_not_lift() -> None:
    est = HoverThrustEstimator(0.30)
    assert not est.fuse_on_ground(0.2, 1.0)  # below the estimate: says nothing
    assert est.hover_throttle == 0.30
    for _ in range(200):
        est.fuse_on_ground(0.33, 1.0)
    assert 0.30 < est.hover_throttle <= 0.33
    assert est.hover_throttle == pytest.approx(0.33, abs=1e-3)


@settings(max_examples=200, deadline=None)
@given(
    start=st.floats(0.1, 0.9),
    samples=st.lists(
        st.tuples(
            st.floats(-1e6, 1e6) | st.sampled_from([math.nan, math.inf, -math.inf]),
            st.floats(-2.0, 2.0) | st.just(math.nan),
            st.floats(-1.0, 1.0),
            st.booleans(),
        ),
        max_size=60,
    ),
)
def test_estimate_always_finite_and_inside_its_bounds(
    start: float, samples: list[tuple[float, float, float, bool]]
) -> None:
    est = HoverThrustEstimator(start)
    lo, hi = est.bounds
    for accel, throttle, tilt, ground in samples:
        est.predict(DT)
        if ground:
            est.fuse_on_ground(throttle, tilt)
        else:
            est.fuse(accel, throttle, tilt, DT)
        assert math.isfinite(est.hover_throttle)
        assert lo - 1e-12 <= est.hover_throttle <= hi + 1e-12
        assert 0.0 < est.variance <= 1.0
        assert math.isfinite(est.accel_variance) and est.accel_variance > 0.0


@settings(max_examples=60, deadline=None)
@given(truth=st.floats(0.2, 0.7), offset=st.floats(-0.1, 0.1))
def test_noise_free_data_converges_to_the_truth(truth: float, offset: float) -> None:
    est = HoverThrustEstimator(truth * (1.0 + offset))
    for throttle in np.linspace(truth * 0.95, truth * 1.05, 240):
        est.predict(DT)
        est.fuse(G * (float(throttle) / truth - 1.0), float(throttle), 1.0, DT)
    assert est.hover_throttle == pytest.approx(truth, rel=2e-3)


def test_bad_config_names_the_field() -> None:
    with pytest.raises(ValueError, match="hover thrust gate must be in"):
        HoverThrustConfig(gate=0.0)
    with pytest.raises(ValueError, match="hover thrust hover_throttle must be in"):
        HoverThrustEstimator(1.5)


def test_vertical_acceleration_of_a_constant_acceleration() -> None:
    va = VerticalAcceleration(dt=DT, cutoff_hz=2.0, velocity_cutoff_hz=0.0)
    assert va.update(0.0, 0.4) is None  # the first sample starts the filters
    out = None
    for k in range(1, 600):
        out = va.update(1.5 * k * DT, 0.4)
    assert out is not None
    assert out[0] == pytest.approx(1.5, rel=1e-6)
    assert out[1] == pytest.approx(0.4)
    assert va.update(math.nan, 0.4) is None


def test_the_throttle_gets_the_same_lag_as_the_acceleration() -> None:
    # v̇ follows the throttle exactly (a = 10·(T − 0.5)); after a throttle step, the
    # filtered pair must agree at every tick, which holds only if both paths lag alike.
    va = VerticalAcceleration(dt=DT, cutoff_hz=2.0, velocity_cutoff_hz=10.0)
    alpha_v = DT / (DT + 1.0 / (2 * math.pi * 10.0))
    v_true, v_est = 0.0, 0.0
    va.update(v_est, 0.5)
    for k in range(240):
        throttle = 0.5 if k < 20 else 0.6
        v_true += 10.0 * (throttle - 0.5) * DT
        v_est += alpha_v * (v_true - v_est)  # the velocity estimator's low-pass
        out = va.update(v_est, throttle)
        assert out is not None
        assert out[0] == pytest.approx(10.0 * (out[1] - 0.5), abs=1e-9)


def _closed_loop_hover(told: float, truth: float, *, learn: bool, seconds: float) -> list[float]:
    """The paper's SMC holding 1 m on the sim plant whose real hover throttle is ``truth``
    while the thrust map believes ``told``: each second's worst |z error|, m."""
    from gcs.core.controller import KernelController
    from gcs.core.estimator import ESTIMATOR_SIZE, estimator_init, estimator_update, lowpass_alpha
    from gcs.sim.plant import SimPlant

    law, plant = KernelController("smc"), SimPlant("autopilot")
    weight = law.vehicle.hover_thrust
    state = np.zeros(12)
    state[2] = 1.0
    plant.reset(state)
    memory, est = np.empty(ESTIMATOR_SIZE), state.copy()
    estimator_init(state, DT, memory)
    alpha = lowpass_alpha(DT, 10.0)
    rng = np.random.default_rng(3)
    hte, accel = HoverThrustEstimator(told), VerticalAcceleration(dt=DT)
    ref = np.zeros(12)
    ref[2] = 1.0
    worst: list[float] = []
    sent: float | None = None
    for k in range(round(seconds / DT)):
        pose = plant.state[[0, 1, 2, 6, 7, 8]] + rng.normal(0.0, 3e-4, 6)
        estimator_update(pose, True, alpha, DT, memory, est)
        if learn and sent is not None:
            pair = accel.update(est[5], sent)
            hte.predict(DT)
            if pair is not None:
                hte.fuse(pair[0], pair[1], math.cos(est[6]) * math.cos(est[7]), DT)
        cmd, _ = law.step(est, ref)
        sent = min(max(hte.hover_throttle * cmd[3] / weight, 0.0), 1.0)
        flown = cmd.copy()
        flown[3] = weight * sent / truth  # what the real rotors give for that throttle
        plant.step(flown, DT)
        if k % 120 == 0:
            worst.append(0.0)
        worst[-1] = max(worst[-1], abs(plant.state[2] - 1.0))
    return worst


@pytest.mark.parametrize("told", [0.369 * 0.9, 0.369 * 1.1])
def test_closed_loop_hover_error_under_3_mm_within_10_s(told: float) -> None:
    learned = _closed_loop_hover(told, 0.369, learn=True, seconds=10.0)
    assert learned[-1] <= 3e-3  # the 10th second
    fixed = _closed_loop_hover(told, 0.369, learn=False, seconds=10.0)
    assert fixed[-1] > 50e-3  # without it the z channel cannot hold (σz < the 1 m/s^2 bias)

"""The mocap velocity estimator: difference + first-order low-pass, warm start, gaps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gcs.core.estimator import (
    ESTIMATOR_SIZE,
    MocapNoise,
    estimator_init,
    estimator_update,
    lowpass_alpha,
)

DT = 1.0 / 120.0
ALPHA = lowpass_alpha(DT, 10.0)


def test_alpha_formula() -> None:
    assert ALPHA == pytest.approx(DT / (DT + 1.0 / (2 * math.pi * 10.0)))
    assert ALPHA == pytest.approx(0.3436, abs=1e-4)


def _start(state0: np.ndarray) -> np.ndarray:
    memory = np.empty(ESTIMATOR_SIZE)
    estimator_init(state0, DT, memory)
    return memory


@given(st.lists(st.floats(-5, 5), min_size=3, max_size=3), st.floats(-1, 1))
def test_warm_start_tracks_constant_velocity_exactly(v: list[float], r: float) -> None:
    state0 = np.zeros(12)
    state0[3:6] = v
    state0[11] = r
    memory = _start(state0)
    est = np.zeros(12)
    for k in range(20):
        pose = np.array([v[0] * k * DT, v[1] * k * DT, v[2] * k * DT, 0, 0, r * k * DT])
        pose[5] = (pose[5] + math.pi) % (2 * math.pi) - math.pi
        estimator_update(pose, True, ALPHA, DT, memory, est)
        np.testing.assert_allclose(est[3:6], v, atol=1e-9)
        assert est[11] == pytest.approx(r, abs=1e-9)


def test_velocity_step_is_filtered_first_order() -> None:
    memory = _start(np.zeros(12))
    est = np.zeros(12)
    x = 0.0
    for k in range(5):
        x += 1.0 * DT  # the body starts moving at 1 m/s
        estimator_update(np.array([x, 0, 0, 0, 0, 0]), True, ALPHA, DT, memory, est)
        assert est[3] == pytest.approx(1.0 - (1.0 - ALPHA) ** (k + 1))


def test_dropout_dead_reckons_and_spans_the_gap() -> None:
    state0 = np.zeros(12)
    state0[3] = 1.0
    memory = _start(state0)
    est = np.zeros(12)
    estimator_update(np.zeros(6), True, ALPHA, DT, memory, est)
    estimator_update(np.zeros(6), False, ALPHA, DT, memory, est)
    assert est[0] == pytest.approx(1.0 * DT)  # predicted along the velocity
    estimator_update(np.zeros(6), False, ALPHA, DT, memory, est)
    assert est[0] == pytest.approx(2.0 * DT)
    estimator_update(np.array([3 * DT, 0, 0, 0, 0, 0]), True, ALPHA, DT, memory, est)
    assert est[3] == pytest.approx(1.0)  # the 3-tick difference, not 3x the speed
    assert est[0] == pytest.approx(3 * DT)


def test_yaw_rate_across_the_wrap() -> None:
    state0 = np.zeros(12)
    state0[8] = math.pi - 0.01
    state0[11] = 1.2
    memory = _start(state0)
    est = np.zeros(12)
    psi = math.pi - 0.01
    for _ in range(10):
        wrapped = (psi + math.pi) % (2 * math.pi) - math.pi
        estimator_update(np.array([0, 0, 0, 0, 0, wrapped]), True, ALPHA, DT, memory, est)
        assert est[11] == pytest.approx(1.2, abs=1e-9)
        psi += 1.2 * DT
    assert est[8] < 0.0  # it did cross +π


def test_noise_draw_is_seeded_and_scaled() -> None:
    m = MocapNoise(position_mm=2.0, angle_mrad=1.0, dropout=0.25)
    a, da = m.draw(20000, 3)
    streams = m.streams(3)
    chunks = [streams.draw(n) for n in (1, 999, 19000)]
    np.testing.assert_array_equal(a, np.vstack([c[0] for c in chunks]))
    np.testing.assert_array_equal(da, np.concatenate([c[1] for c in chunks]))
    quiet = MocapNoise(position_mm=2.0, angle_mrad=1.0).draw(20000, 3)[0]
    np.testing.assert_array_equal(a, quiet)  # dropouts do not change the noise
    assert np.std(a[:, 0]) == pytest.approx(2e-3, rel=0.05)
    assert np.std(a[:, 5]) == pytest.approx(1e-3, rel=0.05)
    assert da.mean() == pytest.approx(0.25, abs=0.02)


@pytest.mark.parametrize(
    ("kw", "needle"),
    [
        ({"position_mm": -1.0}, "mocap position_mm must be in [0, 1000] mm"),
        ({"latency_ticks": 2.5}, "mocap latency_ticks must be a whole number"),
        ({"latency_ticks": 500}, "mocap latency_ticks"),
        ({"dropout": 1.0}, "mocap dropout must be in [0, 0.9]"),
    ],
)
def test_mocap_validation(kw: dict[str, float], needle: str) -> None:
    with pytest.raises(ValueError) as info:
        MocapNoise(**kw)  # type: ignore[arg-type]
    assert needle in str(info.value)

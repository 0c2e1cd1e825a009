"""The RMSE panel's arithmetic, against hand-derived values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.ui._rmse import RmseTracker, error_units


def test_error_units_are_mm_and_wrapped_degrees() -> None:
    e = error_units(
        np.array([1.0, 2.0, 3.0]), np.array([0.999, 2.002, 3.0]), math.pi - 0.01, -math.pi + 0.01
    )
    assert e[0:3] == pytest.approx([1.0, -2.0, 0.0])
    assert e[3] == pytest.approx(math.degrees(-0.02))  # across ±π the short way


def test_constant_error_gives_that_rmse_everywhere() -> None:
    tr = RmseTracker(window_s=1.0)
    for k in range(240):
        tr.add(k / 120, np.array([3.0, -4.0, 0.0, 1.0]), lap=k // 120)
    for row in (tr.total(), tr.window(), *tr.laps()):
        assert row.rmse == pytest.approx((3.0, 4.0, 0.0, 1.0))
    assert tr.total().samples == 240
    assert tr.window().samples == 121  # t in [0.99..., 1.99...]: 1 s of 120 Hz, both ends
    assert [r.label for r in tr.laps()] == ["lap 1", "lap 2"]


def test_window_forgets_old_samples() -> None:
    tr = RmseTracker(window_s=1.0)
    for k in range(120):
        tr.add(k / 120, np.array([10.0, 0.0, 0.0, 0.0]))
    for k in range(120, 360):
        tr.add(k / 120, np.array([2.0, 0.0, 0.0, 0.0]))
    assert tr.window().rmse[0] == pytest.approx(2.0)
    # Since start: sqrt((120*100 + 240*4) / 360)
    assert tr.total().rmse[0] == pytest.approx(math.sqrt((12000 + 960) / 360))
    assert tr.total().max_abs[0] == 10.0


def test_non_finite_samples_are_skipped_and_reset_clears() -> None:
    tr = RmseTracker()
    tr.add(0.0, np.array([math.nan, 0.0, 0.0, 0.0]))
    assert tr.total().samples == 0
    tr.add(0.0, np.array([1.0, 0.0, 0.0, 0.0]))
    tr.reset()
    assert tr.total().samples == 0 and tr.window().samples == 0 and tr.laps() == []


@settings(max_examples=50)
@given(st.lists(st.floats(-100, 100, allow_nan=False), min_size=1, max_size=300))
def test_since_start_equals_numpy(errors: list[float]) -> None:
    tr = RmseTracker(window_s=1e9)
    for k, e in enumerate(errors):
        tr.add(k / 120, np.array([e, 0.0, 0.0, 0.0]))
    expected = math.sqrt(float(np.mean(np.square(errors))))
    assert tr.total().rmse[0] == pytest.approx(expected, rel=1e-9, abs=1e-9)
    assert tr.window().rmse[0] == pytest.approx(expected, rel=1e-6, abs=1e-6)

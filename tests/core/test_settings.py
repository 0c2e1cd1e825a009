"""The one table of gain ranges, its check, and the rolling RMSE."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gcs.core.metrics import RollingRmse
from gcs.core.pid import PID_GAIN_NAMES
from gcs.core.settings import GAIN_LIMITS, ControllerSettings, check_gain
from gcs.core.smc import ALL_GAIN_NAMES


def test_every_gain_has_a_range_that_builds() -> None:
    assert set(GAIN_LIMITS) == set(ALL_GAIN_NAMES + PID_GAIN_NAMES)
    for name, (lo, hi) in GAIN_LIMITS.items():
        floor = max(lo, 1e-4)  # λ and ε are open at 0 in the dataclasses
        for value in (floor, hi):
            assert ControllerSettings().apply({name: value}).all_gains()[name] == value


@pytest.mark.parametrize(
    ("name", "value", "needle"),
    [
        ("lambda_x", 0.0, "gains: lambda_x must be in [0.1, 20], got 0.0"),
        ("epsilon", math.nan, "gains: epsilon must be in [0.0001, 5], got nan"),
        ("sigma_z", "1", "gains: sigma_z must be a number in [0, 10], got '1'"),
        ("sigma_z", True, "gains: sigma_z must be a number in [0, 10], got True"),
        ("kp_z", 10**400, "gains: kp_z must be in [0, 100], got 1000"),
        ("k1", 1.0, "gains: unknown gain 'k1'; allowed: lambda_x"),
        ("tilt_max_deg", 1.0, "gains: tilt_max_deg is a controller option, not a gain"),
    ],
)
def test_check_gain_refuses_in_one_line(name: str, value: object, needle: str) -> None:
    with pytest.raises(ValueError) as info:
        check_gain(name, value)
    assert str(info.value).startswith(needle) and "\n" not in str(info.value)


@given(st.sampled_from(sorted(GAIN_LIMITS)), st.floats(allow_nan=True))
def test_check_gain_accepts_exactly_the_range(name: str, value: float) -> None:
    lo, hi = GAIN_LIMITS[name]
    if lo <= value <= hi:
        assert check_gain(name, value) == value
    else:
        with pytest.raises(ValueError, match=f"{name} must be in"):
            check_gain(name, value)


def test_rolling_rmse_forgets_what_left_the_window() -> None:
    r = RollingRmse(2)
    assert r.mm() == (0.0, 0.0, 0.0)
    r.add(np.array([0.003, 0.0, 0.004]))
    assert r.mm() == pytest.approx((3.0, 0.0, 4.0))
    r.add(np.array([0.001, 0.0, 0.0]))
    assert r.mm() == pytest.approx((math.sqrt(5.0), 0.0, math.sqrt(8.0)))
    r.add(np.array([0.001, 0.002, 0.0]))  # the first sample is gone
    assert r.mm() == pytest.approx((1.0, math.sqrt(2.0), 0.0))
    r.reset()
    assert r.mm() == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="window must be at least 1"):
        RollingRmse(0)

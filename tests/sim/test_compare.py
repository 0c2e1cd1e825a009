"""``gcs sim compare``: the gust metrics by hand, and every law in the table."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.core.trajectories import Hover
from gcs.plugins import discover, simulate_with_plugins
from gcs.sim.compare import CONTROLLERS, GUST, RECOVERED_MM, gust_response, run_compare
from gcs.sim.runner import Scenario, SimResult


def _result(err_mm: list[float], dt: float = 0.5) -> SimResult:
    n = len(err_mm)
    truth = np.zeros((n, 12))
    truth[:, 0] = np.array(err_mm) * 1e-3
    scenario = Scenario(name="h", trajectory=Hover(duration=dt * (n - 1)))
    z = np.zeros((n, 12))
    return SimResult(scenario, np.arange(n) * dt, truth, z, z, np.zeros((n, 5)), z, 0.0)


def test_gust_response_by_hand() -> None:
    # t:          0    0.5  1.0  1.5  2.0   2.5  3.0  3.5
    r = _result([9.0, 1.0, 30.0, 8.0, 4.0, 6.0, 2.0, 1.0])
    peak, recovery = gust_response(r, start=1.0)
    assert peak == pytest.approx(30.0)  # the 9 mm before the start does not count
    assert recovery == pytest.approx(2.0)  # below 5 mm for good from t = 3.0
    assert gust_response(_result([1.0, 2.0, 9.0]), start=0.0) == (pytest.approx(9.0), None)
    assert gust_response(_result([1.0, 2.0, 3.0]), start=0.0)[1] == 0.0
    assert RECOVERED_MM == 5.0


def test_every_law_with_the_real_gust_plugin() -> None:
    gust = discover(entry_points=False).of("plant")["gust"]
    rows = run_compare(
        fly_gust=lambda s: simulate_with_plugins(s, plant_options=[gust.plant_option(GUST)])
    )
    assert {"smc-i", "stsmc", "smc-adaptive"} <= set(CONTROLLERS)
    by = {(r["case"], r["controller"]): r for r in rows}
    assert len(by) == len(rows) == 7 * len(CONTROLLERS)
    gusts = {c: by[("hover, gust 0.3 N", c)] for c in CONTROLLERS}
    # The laws that remove a constant disturbance cut the gust's peak (measured 135, 110, 88).
    assert gusts["smc"]["max_error_mm"] == pytest.approx(134.81, abs=0.5)
    assert gusts["smc-i"]["max_error_mm"] < 0.9 * gusts["smc"]["max_error_mm"]
    assert gusts["stsmc"]["max_error_mm"] < 0.7 * gusts["smc"]["max_error_mm"]
    assert gusts["smc"]["recovery_s"] == pytest.approx(3.85, abs=0.05)
    wind = {c: by[("hover, wind 0.2 N", c)]["rmse_mm"] for c in CONTROLLERS}
    assert wind["smc"]["x"] > 100.0 and wind["smc-i"]["x"] < 5.0 and wind["stsmc"]["y"] < 5.0
    assert all(r["recovery_s"] is None for r in rows if "gust" not in r["case"])

"""The laws beyond the boundary layer in the simulator: the numbers issue 16 asks for.

Each case is the one ``gcs sim compare`` flies (seed 0, the autopilot plant, default
mocap noise); the bounds carry the measured figure and a margin for numba's and the
libm's last bits, not for behaviour.
"""

from __future__ import annotations

import pytest

from gcs.core.estimator import MocapNoise
from gcs.core.smc import SmcOptions
from gcs.core.trajectories import Circle, Hover
from gcs.sim.runner import Scenario, simulate


def _summary(controller: str, **kw: object) -> dict:
    return simulate(Scenario(name="t", controller=controller, **kw)).summary()  # type: ignore[arg-type]


WIND = {"trajectory": Hover(), "wind": (0.2, 0.2, 0.0)}


@pytest.mark.parametrize(
    ("law", "x_mm", "y_mm", "chatter"),
    [("smc-i", 0.99, 1.57, 0.260), ("stsmc", 0.75, 0.42, 0.922), ("smc-i-pid", 0.99, 1.57, 0.26)],
)
def test_wind_offset_is_gone(law: str, x_mm: float, y_mm: float, chatter: float) -> None:
    s = _summary(law, **WIND)
    assert s["rmse_mm"]["x"] == pytest.approx(x_mm, abs=0.05)
    assert s["rmse_mm"]["y"] == pytest.approx(y_mm, abs=0.05)
    assert s["rmse_mm"]["x"] <= 5.0 and s["rmse_mm"]["y"] <= 5.0  # issue 16's goal
    assert s["chatter_deg_per_tick"] == pytest.approx(chatter, abs=0.01)
    assert s["chatter_deg_per_tick"] <= 1.0


def test_classic_and_adaptive_keep_the_boundary_layer_offset() -> None:
    smc, adaptive = _summary("smc", **WIND), _summary("smc-adaptive", **WIND)
    assert smc["rmse_mm"]["x"] == pytest.approx(144.13, abs=0.05)
    assert adaptive["rmse_mm"] == smc["rmse_mm"]  # the wind keeps s inside the layer


@pytest.mark.parametrize(("law", "x_mm", "y_mm"), [("smc-i", 8.36, 11.59), ("stsmc", 1.18, 1.26)])
def test_circle_no_worse_than_smc(law: str, x_mm: float, y_mm: float) -> None:
    smc, s = _summary("smc", trajectory=Circle()), _summary(law, trajectory=Circle())
    assert s["rmse_mm"]["x"] == pytest.approx(x_mm, abs=0.05)
    assert s["rmse_mm"]["y"] == pytest.approx(y_mm, abs=0.05)
    assert s["rmse_mm"]["x"] <= smc["rmse_mm"]["x"] and s["rmse_mm"]["y"] <= smc["rmse_mm"]["y"]


def _disparity(s: dict) -> float:
    x, y = s["rmse_mm"]["x"], s["rmse_mm"]["y"]
    return abs(x - y) / max(x, y)


@pytest.mark.parametrize(
    ("law", "mode", "disparity"),
    [("smc", "lead", 0.12), ("smc-i", "lead", 0.07), ("stsmc", "dc", 0.06)],
)
def test_autopilot_compensation_evens_x_and_y(law: str, mode: str, disparity: float) -> None:
    s = _summary(law, trajectory=Circle(), options=SmcOptions(autopilot_compensation=mode))  # type: ignore[arg-type]
    assert _disparity(s) == pytest.approx(disparity, abs=0.01)
    assert _disparity(s) < 0.20  # issue 16's goal


def test_without_compensation_y_lags_x_on_the_circle() -> None:
    assert _disparity(_summary("smc", trajectory=Circle())) == pytest.approx(0.24, abs=0.01)


def test_stsmc_chatter_per_second_stays_bounded_as_the_tick_shrinks() -> None:
    quiet = MocapNoise(position_mm=0.0, angle_mrad=0.0)
    rates = (120.0, 240.0, 480.0)
    chatter = [
        _summary("stsmc", trajectory=Hover(duration=8.0), wind=(0.2, 0.2, 0.0), rate_hz=hz,
                 mocap=quiet)["chatter_deg_per_tick"]
        for hz in rates
    ]  # fmt: skip
    per_second = [c * hz for c, hz in zip(chatter, rates, strict=True)]
    assert chatter[0] < 0.05  # measured 0.033 °/tick: no boundary layer, and no chatter
    assert chatter[1] < 0.6 * chatter[0] and chatter[2] < 0.6 * chatter[1]
    assert max(per_second) < 1.1 * per_second[0]  # ≈ 4 °/s at every rate

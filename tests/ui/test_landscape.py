"""The UI's gain landscape: each cell is `gcs sim` with those gains, and bad axes are refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.core.settings import ControllerSettings
from gcs.core.trajectories import Circle
from gcs.sim.runner import Scenario, simulate
from gcs.ui.landscape import cell_label, fly_landscape, landscape_html


def test_a_cell_is_gcs_sim_with_its_gains_and_the_rest_flying() -> None:
    flying = {"lambda_y": 3.0, "epsilon": 0.4}
    seen: list[tuple[int, int]] = []
    land = fly_landscape(
        trajectory=Circle(laps=1), controller="smc", gains=flying,
        x=("lambda_x", 1.0, 5.0, 3), y=("sigma_x", 0.5, 3.0, 2), model=None,
        progress=lambda done, total: seen.append((done, total)),
    )  # fmt: skip
    assert land.rmse_xy.shape == (2, 3) and seen[-1] == (6, 6)
    i, j = 1, 2
    s = ControllerSettings().apply({**flying, "lambda_x": 5.0, "sigma_x": 3.0})
    run = simulate(Scenario(name="c", trajectory=Circle(laps=1), gains=s.gains)).summary()
    assert land.rmse_xy[i, j] == math.hypot(run["rmse_mm"]["x"], run["rmse_mm"]["y"])
    assert land.chatter[i, j] == run["chatter_deg_per_tick"]
    best = land.best()
    assert best is not None and land.ranked()[0] == best
    ok = land.chatter <= 1.0
    assert land.rmse_xy[best] == np.min(land.rmse_xy[ok])
    text = landscape_html(land, current=(1.0, 0.5))
    assert "○" in text and "×" in text and "data-testid='cell-0-0'" in text
    assert cell_label(land, (0, 0)).startswith("λx 1, σx 0.5: ")


@pytest.mark.parametrize(
    ("x", "y", "message"),
    [
        (("lambda_x", 1.0, 500.0, 3), ("sigma_x", 0, 1, 3), "lambda_x must be in"),
        (("lambda_x", 3.0, 1.0, 3), ("sigma_x", 0, 1, 3), "low must be below high"),
        (
            ("lambda_x", 1.0, 3.0, 40),
            ("sigma_x", 0, 1, 3),
            r"cells must be a whole number in \[2, 16\]",
        ),
        (("lambda_x", 1.0, 3.0, 3), ("lambda_x", 0.5, 1, 3), "x and y must be different gains"),
        (("mass", 1.0, 3.0, 3), ("sigma_x", 0, 1, 3), "gain must be one of"),
    ],
)
def test_a_bad_axis_is_one_line(x: tuple, y: tuple, message: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ValueError, match=message):
        fly_landscape(trajectory=Circle(), controller="smc", gains={}, x=x, y=y, model=None)


def test_a_plugin_law_cannot_fly_a_landscape() -> None:
    with pytest.raises(ValueError, match="controller 'pd' is not a built-in law"):
        fly_landscape(
            trajectory=Circle(), controller="pd", gains={},
            x=("lambda_x", 1.0, 2.0, 2), y=("sigma_x", 0.5, 1.0, 2), model=None,
        )  # fmt: skip

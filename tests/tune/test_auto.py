"""Autotune's preset, flown by `gcs sim --gains`, gives the figures it promised."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gcs.cli import main
from gcs.core.vehicle_model import TABLE_I_MODEL
from gcs.tune.auto import corner_models


@pytest.mark.slow
def test_the_preset_flies_as_promised(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    preset = tmp_path / "tuned.toml"
    # The smallest budget: one generation of one member per gain, one seed.
    argv = ["tune", "auto", "--scenario", "step", "--robust", "0.1", "--seeds", "1",
            "--maxiter", "1", "--popsize", "1", "--workers", "2", "--out", str(preset),
            "--json"]  # fmt: skip
    assert main(argv) == 0
    promised = json.loads(capsys.readouterr().out)
    text = preset.read_text(encoding="utf-8")
    assert "# Predicted nominal" in text and "# Predicted worst case" in text
    assert main(["sim", "step", "--gains", str(preset), "--seed", "0", "--json"]) == 0
    flown = json.loads(capsys.readouterr().out)
    assert flown["settings"]["gains"] | promised["gains"] == flown["settings"]["gains"]
    nominal = promised["nominal"]
    assert flown["rmse_mm"] == {
        "x": nominal["rmse_x_mm"], "y": nominal["rmse_y_mm"], "z": nominal["rmse_z_mm"]
    }  # fmt: skip
    assert flown["chatter_deg_per_tick"] == nominal["chatter_deg_per_tick"]
    assert flown["max_tilt_cmd_deg"] == nominal["max_tilt_deg"]
    worst = promised["worst"]
    assert max(worst["rmse_x_mm"], worst["rmse_y_mm"]) >= max(
        nominal["rmse_x_mm"], nominal["rmse_y_mm"]
    )


def test_the_corners_move_every_eq13_coefficient() -> None:
    corners = corner_models(TABLE_I_MODEL, 0.2)
    assert len(corners) == 5 and corners[0] == TABLE_I_MODEL
    up = corners[1].roll.eq13
    assert up == pytest.approx(tuple(1.2 * v for v in TABLE_I_MODEL.roll.eq13))


def test_auto_errors_are_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["tune", "auto", "--scenario", "step", "--robust", "0.9"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--robust must be in [0, 0.5]" in err

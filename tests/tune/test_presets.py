"""Per-vehicle presets: what `gcs tune auto --out` writes flies alone, and the shipped
presets (gcs/data) load by name."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gcs._cliutil import preset_names, resolve_preset
from gcs.cli import main
from gcs.core.settings import ControllerSettings
from gcs.core.vehicle_model import VehicleModel
from gcs.sim.settings import settings_from_toml
from gcs.tune.auto import AutoResult, preset_toml

FIGURES = {
    "rmse_x_mm": 1.0, "rmse_y_mm": 2.0, "rmse_z_mm": 0.1, "chatter_deg_per_tick": 0.5,
    "max_tilt_deg": 3.0, "at_tilt_limit": 0.0, "at_thrust_limit": 0.0,
}  # fmt: skip


def test_a_preset_holds_the_tuned_gains_over_the_base_settings() -> None:
    base = ControllerSettings().apply(
        {"lambda_psi": 0.5, "autopilot_compensation": "lead", "ap_roll_gain": 0.84,
         "z_drag": True, "kp_z": 3.0}
    )  # fmt: skip
    result = AutoResult(
        gains={"lambda_x": 1.5, "sigma_x": 2.25}, nominal=FIGURES, worst=FIGURES,
        evaluations=1, wall_seconds=0.1, message="done",
    )  # fmt: skip
    text = preset_toml(result, command="c", robust=0.2, seeds=[0, 1], base=base, controller="smc-i")
    assert "--controller smc-i" in text
    assert settings_from_toml(text) == base.apply(result.gains)
    # Nothing of the defaults is written out: only what differs.
    assert "lambda_y" not in text and "tilt_max_deg" not in text


def test_the_shipped_presets_load_by_name(capsys: pytest.CaptureFixture[str]) -> None:
    assert "px4-sih" in preset_names("gains") and "px4-sih" in preset_names("model")
    for name in preset_names("gains"):
        settings_from_toml(Path(resolve_preset(name, "gains")).read_text(encoding="utf-8"))
    for name in preset_names("model"):
        VehicleModel.from_toml(Path(resolve_preset(name, "model")).read_text(encoding="utf-8"))
    assert resolve_preset("no-such-preset", "gains") == "no-such-preset"
    argv = ["sim", "hover", "--controller", "smc-i", "--gains", "px4-sih", "--model", "px4-sih",
            "--duration", "2", "--json"]  # fmt: skip
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["settings"]["plant"] == "identified"
    assert out["settings"]["gains"]["lambda_psi"] == 0.5

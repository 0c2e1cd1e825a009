"""A sweep's cell is exactly the `gcs sim` run with the same gains and seed."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from gcs.cli import main
from gcs.tune.sweep import METRICS, parse_axis


def test_a_cell_equals_gcs_sim(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    table = tmp_path / "cells.csv"
    argv = ["tune", "sweep", "--x", "lambda_x:2:4:2", "--y", "sigma_x:3:3:1", "--scenario",
            "step", "--seed", "7", "--workers", "2", "--csv", str(table), "--json"]  # fmt: skip
    assert main(argv) == 0
    sweep = json.loads(capsys.readouterr().out)
    assert sweep["vehicle_seconds_per_second"] > 0.0
    with table.open(encoding="utf-8") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["lambda_x", "sigma_x", *METRICS]
    assert len(rows) == 3
    for row in rows[1:]:
        lam, sig = row[0], row[1]
        assert main(["sim", "step", "--set", f"lambda_x={lam}", "--set", f"sigma_x={sig}",
                     "--seed", "7", "--json"]) == 0  # fmt: skip
        single = json.loads(capsys.readouterr().out)
        want = [
            single["rmse_mm"]["x"],
            single["rmse_mm"]["y"],
            single["rmse_mm"]["z"],
            single["chatter_deg_per_tick"],
            single["max_tilt_cmd_deg"],
        ]
        assert [float(v) for v in row[2:]] == want  # exactly, not approximately


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--x", "lambda_x:1:6", "--y", "sigma_x:1:2:2"], "--x takes NAME:LO:HI:N"),
        (["--x", "lambda_x:0:6:3", "--y", "sigma_x:1:2:2"], "--x: lambda_x must be in [0.1, 20]"),
        (["--x", "lambda_x:1:6:3", "--y", "sigma_x:1:2:0"], "--y: N must be in [1, 100]"),
        (["--x", "nope:1:6:3", "--y", "sigma_x:1:2:2"], "--x: gain 'nope' is unknown"),
        (["--x", "lambda_x:1:6:3", "--y", "lambda_x:1:2:2"], "two different gains"),
        (["--x", "lambda_x:1:6:3", "--y", "sigma_x:1:2:2", "--seeds", "0"], "--seeds"),
    ],
)
def test_sweep_errors_are_one_line(
    argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["tune", "sweep", "--scenario", "hover", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err


def test_axis_values_include_both_ends() -> None:
    assert parse_axis("--x", "epsilon:0.1:0.5:5").values == pytest.approx([0.1, 0.2, 0.3, 0.4, 0.5])

"""Plugins on the command line: gcs sim, gcs plugins; every mistake one line, exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gcs.cli import main


def _json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:  # type: ignore[type-arg]
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)  # type: ignore[no-any-return]


def test_gcs_sim_flies_a_plugin_trajectory_with_its_parameters(
    capsys: pytest.CaptureFixture[str],
) -> None:
    s = _json(capsys, "sim", "plugin", "--trajectory", "lissajous", "--set", "ratio=3",
              "--set", "laps=1", "--set", "lambda_x=2.5", "--json")  # fmt: skip
    assert s["plugins"]["trajectory"] == "lissajous"
    assert s["plugins"]["values"] == {"lissajous": {"ratio": 3, "laps": 1}}
    assert s["settings"]["gains"]["lambda_x"] == 2.5  # a gain still goes to the core
    assert s["sim_seconds"] == pytest.approx(12.0, abs=0.01)
    assert max(s["rmse_mm"].values()) < 150.0


def test_gcs_sim_with_a_plugin_controller_and_a_gust(capsys: pytest.CaptureFixture[str]) -> None:
    calm = _json(capsys, "sim", "hover", "--duration", "8", "--json")
    gust = _json(capsys, "sim", "hover", "--duration", "8", "--plant-option", "gust",
                 "--set", "peak=0.3", "--json")  # fmt: skip
    assert gust["max_error_mm"] > 20 * calm["max_error_mm"]
    pd = _json(capsys, "sim", "circle", "--laps", "1", "--controller", "pd", "--json")
    assert pd["settings"]["controller"] == "pd" and pd["plugins"]["faults"] == []


GUST = ["sim", "hover", "--plant-option", "gust"]
LISSAJOUS = ["sim", "plugin", "--trajectory", "lissajous"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["sim", "hover", "--controller", "nope"], "--controller must be one of smc, smc-pid"),
        (["sim", "plugin"], "--trajectory NAME goes with the scenario plugin"),
        (["sim", "plugin", "--trajectory", "nope"], "trajectory plugin 'nope' is not loaded"),
        ([*GUST, "--set", "peak=strong"], "parameter peak must be a number"),
        ([*GUST, "--set", "gust.mass=1"], "gust has no parameter 'mass'"),
        ([*LISSAJOUS, "--set", "ratio=9"], "lissajous: ratio in [1, 6]"),
        (["sim", "hover", "--set", "nonsense=1"], "setting 'nonsense' is unknown"),
    ],
)  # fmt: skip
def test_mistakes_are_one_line_and_exit_2(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_a_broken_plugin_is_a_warning_and_the_rest_start(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "oops.py").write_text("raise RuntimeError('half-written')\n")
    assert main(["sim", "hover", "--duration", "2", "--plugins", str(tmp_path), "--json"]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)["scenario"] == "hover"
    assert "warning: plugin file oops.py" in out.err and "half-written" in out.err
    listing = _json(capsys, "plugins", "--plugins", str(tmp_path), "--json")
    names = {p["name"] for p in listing["plugins"]}
    assert {"lissajous", "pd", "gust", "ground_effect", "steps"} <= names
    assert any("oops.py" in p for p in listing["problems"])

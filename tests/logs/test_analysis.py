"""Summaries from a recorded flight: RMSE equal to the live one, gain history, CSV."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from gcs.cli import main
from gcs.logs import export_csv, live_rmse_at_statuses, read_log, summarize

from .conftest import Running


def test_recomputed_live_rmse_equals_every_recorded_status(
    recorded: tuple[Running, list[Path]],
) -> None:
    _, files = recorded
    log = read_log(files[1])
    window = round(10.0 * 120.0)
    compared = 0
    for status, mine, since_start in live_rmse_at_statuses(log):
        if since_start < window:
            continue  # the controller's window began before the start, or is still filling
        for axis in "xyz":
            assert mine[axis] == pytest.approx(getattr(status.rmse_mm, axis), rel=1e-9, abs=1e-12)
        compared += 1
    assert compared >= 5  # a status every 0.5 s over the full-window part of the flight


def test_summary_has_the_run_and_the_gain_history(recorded: tuple[Running, list[Path]]) -> None:
    _, files = recorded
    s = summarize(read_log(files[1]))
    assert s["vehicle"] == "rec1" and s["kind"] == "flight" and s["complete"]
    assert [r["trajectory"] for r in s["runs"]] == ["circle"]
    run = s["runs"][0]
    assert 12.0 < run["t_end"] - run["t_start"] < 14.5
    assert all(0.0 < run["rmse_mm"][a] < 100.0 for a in "xyz")
    assert [(g["ok"], g["new"]) for g in s["gain_changes"]] == [
        (True, {"lambda_x": 3.0}),
        (False, {"lambda_y": 300.0}),
    ]
    assert s["trajectories"] == ["circle"]
    assert 20.0 < s["duration_s"] < 40.0


def test_export_writes_one_csv_per_channel(
    recorded: tuple[Running, list[Path]], tmp_path: Path
) -> None:
    _, files = recorded
    log = read_log(files[1])
    written = export_csv(log, tmp_path / "csv")
    names = {p.name for p in written}
    assert names >= {"telemetry.csv", "status.csv", "events.csv", "commands.csv", "mocap.csv"}
    with (tmp_path / "csv" / "telemetry.csv").open() as f:
        rows = list(csv.DictReader(f))
    tel = log.telemetry()
    assert len(rows) == len(tel)
    assert float(rows[-1]["state.pos.0"]) == tel[-1].state.pos[0]
    assert int(rows[0]["log_time_ns"]) == tel[0].stamp_ns


def test_logs_cli_list_summary_export(
    recorded: tuple[Running, list[Path]],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    _, files = recorded
    assert main(["logs", "list", str(files[0].parent)]) == 0
    out = capsys.readouterr().out
    assert out.count(" rec1 ") == 3 and "circle" in out and "flight 1" in out
    assert main(["logs", "summary", str(files[1])]) == 0
    out = capsys.readouterr().out
    assert "lambda_x 2 → 3  accepted" in out and "refused" in out and "circle" in out
    assert main(["logs", "summary", "--json", str(files[1])]) == 0
    assert json.loads(capsys.readouterr().out)["runs"][0]["trajectory"] == "circle"
    assert main(["logs", "export", str(files[1]), "--csv", str(tmp_path / "out")]) == 0
    assert "telemetry.csv" in capsys.readouterr().out


def test_logs_cli_bad_input_is_one_line_exit_2(
    recorded: tuple[Running, list[Path]],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    _, files = recorded
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    foreign = tmp_path / "foreign.mcap"
    foreign.write_bytes(b"PK\x03\x04 zip data")
    for argv in (
        ["logs", "summary", str(empty)],
        ["logs", "summary", str(foreign)],
        ["logs", "export", str(tmp_path / "nope.mcap"), "--csv", str(tmp_path)],
        ["logs", "list", str(tmp_path / "no-folder")],
        ["replay", str(empty)],
        ["replay", str(foreign)],
        ["replay", str(files[1]), "--speed", "1000"],
        ["logs"],
    ):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("gcs: error: ") and err.count("\n") == 1, (argv, err)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(files[1].read_bytes()[:60_000])
    assert main(["logs", "summary", str(cut)]) == 0
    captured = capsys.readouterr()
    assert captured.err.startswith("gcs: warning: ") and "ends early" in captured.err
    assert "telemetry samples" in captured.out


def test_controller_log_dir_that_is_a_file_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a_file = tmp_path / "taken"
    a_file.write_text("x")
    argv = ["controller", "--vehicle", "ld1", "--no-bus", "--clock", "sim", "--duration", "0.1"]
    assert main([*argv, "--log-dir", str(a_file)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gcs: error: --log-dir") and err.count("\n") == 1, err
    assert main([*argv, "--log-dir", str(tmp_path / "logs")]) == 0
    assert len(list((tmp_path / "logs").glob("ld1-*-session.mcap"))) == 1
    assert main([*argv, "--no-log", "--log-dir", str(tmp_path / "none")]) == 0
    assert not (tmp_path / "none").exists()

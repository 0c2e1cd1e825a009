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
    rec, files = recorded
    s = summarize(read_log(files[1]))
    assert s["vehicle"] == "rec1" and s["kind"] == "flight" and s["complete"]
    assert [r["trajectory"] for r in s["runs"]] == ["circle"]
    run = s["runs"][0]
    # As long as the script flew it (13 s, and more if the test thread stalled).
    flown = rec.times["hold"] - rec.times["start"]
    assert 12.9 < flown and abs(run["t_end"] - run["t_start"] - flown) < 0.25, (run, rec.times)
    assert run["controller"] == "smc" and run["plant_options"] == []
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


def test_a_run_says_which_controller_and_disturbances_flew_it(tmp_path: Path) -> None:
    """pd chosen on the ground, a gust switched on in the middle of the circle."""
    import argparse
    import threading

    from gcs.controller.cli import _plugin_node
    from gcs.controller.node import ControllerNode, NodeConfig
    from gcs.logs import FlightRecorder
    from gcs.plugins._cli import choose_plugins

    from .conftest import command, fly_for, wait_state

    args = argparse.Namespace(plugins=[], controller="smc", trajectory=None, plant_option=[],
                              set=[])  # fmt: skip
    n = _plugin_node(ControllerNode, NodeConfig(vehicle_id="by1", clock="sim"), None,
                     choose_plugins(args))  # fmt: skip
    recorder = FlightRecorder(tmp_path)
    recorder.attach(n)
    stop = threading.Event()
    thread = threading.Thread(target=n.run, kwargs={"stop": stop})
    thread.start()
    try:
        assert command(n, "controller", name="pd")["ok"]
        assert command(n, "arm")["ok"] and command(n, "takeoff", height=1.0)["ok"]
        fly_for(n, 6.0)
        assert command(n, "trajectory", name="circle", params={"laps": 1})["ok"]
        assert command(n, "start")["ok"]
        fly_for(n, 4.0)
        gust = {"name": "gust", "params": {"peak": 0.2, "start": 0.0, "length": 1.0}}
        assert command(n, "plant_options", options=[gust])["ok"]
        fly_for(n, 8.0)
        assert command(n, "land")["ok"]
        wait_state(n, "DISARMED")
    finally:
        stop.set()
        thread.join(10)
        recorder.close()
        n.close()
    flight = next(f for f in recorder.files if f.name.endswith("-flight.mcap"))
    s = summarize(read_log(flight))
    assert [(r["controller"], r["plant_options"]) for r in s["runs"]] == [("pd", ["gust"])]
    assert main(["logs", "summary", str(flight)]) == 0

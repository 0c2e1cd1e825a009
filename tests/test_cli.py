"""The ``gcs`` command line, used as a person would use it.

A few end-to-end cases run the real console entry point in a child process
(``python -m gcs.cli``); the many bad-input cases call ``main([...])`` in-process, which
is the same code path without the interpreter start-up.
"""

from __future__ import annotations

import csv
import importlib.util
import itertools
import json
import math
import os
import subprocess
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest

from gcs.cli import main

REPO = Path(__file__).resolve().parents[1]
DT = 1.0 / 120.0
HAS_MATPLOTLIB = importlib.util.find_spec("matplotlib") is not None

SUMMARY_KEYS = {
    "scenario",
    "rmse_mm",
    "yaw_rmse_deg",
    "max_error_mm",
    "max_tilt_cmd_deg",
    "chatter_deg_per_tick",
    "sim_seconds",
    "wall_seconds",
    "settings",
}
TABLE_I_GAINS = {
    "lambda_x": 2.0,
    "lambda_y": 2.0,
    "lambda_z": 10.0,
    "lambda_psi": 2.0,
    "sigma_x": 1.5,
    "sigma_y": 1.5,
    "sigma_z": 1.0,
    "sigma_psi": 1.5,
    "epsilon": 0.5,
}
# After Table I's nine, in the JSON as in SlidingModeGains: the gains of smc-i, stsmc and
# smc-adaptive (docs/paper.md, "Beyond the boundary layer").
DEFAULT_GAINS = {
    **TABLE_I_GAINS,
    "lambda_i_x": 2.0,
    "lambda_i_y": 2.0,
    "lambda_i_z": 50.0,
    "lambda_i_psi": 2.0,
    "k1_x": 1.0,
    "k1_y": 1.0,
    "k1_z": 3.0,
    "k1_psi": 1.0,
    "k2_x": 0.3,
    "k2_y": 0.3,
    "k2_z": 2.0,
    "k2_psi": 0.3,
    "gamma": 2.0,
    "rho": 0.2,
    "sigma_min": 0.5,
    "sigma_max": 5.0,
}

WAYPOINTS_TOML = """\
# t in s; x, y, z in m; yaw_deg in degrees
[[waypoint]]
t = 0.0
x = 0.0
y = 0.0
z = 1.0
yaw_deg = 0.0

[[waypoint]]
t = 2.0
x = 0.3
y = 0.1
z = 1.2
yaw_deg = 20.0

[[waypoint]]
t = 4.0
x = 0.0
y = 0.2
z = 1.0
yaw_deg = 0.0
"""
WAYPOINTS_JSON = json.dumps(
    {
        "waypoints": [
            {"t": 0.0, "x": 0.0, "y": 0.0, "z": 1.0},
            {"t": 2.0, "x": 0.3, "y": 0.1, "z": 1.2},
            {"t": 4.0, "x": 0.0, "y": 0.2, "z": 1.0},
        ]
    }
)
WAYPOINTS_CSV = "t,x,y,z\n0,0,0,1\n2,0.3,0.1,1.2\n4,0,0.2,1\n"
DECREASING_TOML = """\
[[waypoint]]
t = 0.0
x = 0.0
y = 0.0
z = 1.0

[[waypoint]]
t = 2.0
x = 0.5
y = 0.0
z = 1.0

[[waypoint]]
t = 1.0
x = 0.5
y = 0.5
z = 1.0
"""


# ---------------------------------------------------------------- helpers


def run_gcs(*args: str, cwd: Path, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    """Runs ``gcs ARGS`` in a child process, importable whether installed or not."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
    return subprocess.run(
        [sys.executable, "-m", "gcs.cli", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def run_main(argv: Sequence[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Calls ``main`` in-process; an exception escaping it would be a user's Traceback."""
    try:
        status = main(list(argv))
    except Exception as exc:  # pragma: no cover - only reached on a bug
        captured = capsys.readouterr()
        pytest.fail(
            f"gcs {' '.join(argv)} raised {exc.__class__.__name__}: {exc} "
            f"(a user would see a Traceback); stderr: {captured.err!r}"
        )
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def sim_json(capsys: pytest.CaptureFixture[str], *args: str) -> dict[str, Any]:
    """``gcs sim ARGS --json`` in-process, parsed."""
    status, out, err = run_main(["sim", *args, "--json"], capsys)
    assert status == 0, err
    data = json.loads(out)
    assert isinstance(data, dict)
    return data


def numbers(value: Any) -> Iterator[float]:
    """Every int or float (not bool) inside a JSON value."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return
    if isinstance(value, int | float):
        yield float(value)
    elif isinstance(value, dict):
        for v in value.values():
            yield from numbers(v)
    elif isinstance(value, list):
        for v in value:
            yield from numbers(v)


def without_wall_time(summary: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in summary.items() if k != "wall_seconds"}


def assert_summary_contract(data: dict[str, Any], scenario: str, seconds: float) -> None:
    missing = SUMMARY_KEYS - set(data)
    assert not missing, f"summary lacks {sorted(missing)}"
    assert data["scenario"] == scenario
    assert set(data["rmse_mm"]) == {"x", "y", "z"}
    for key in ("yaw_rmse_deg", "max_error_mm", "max_tilt_cmd_deg", "chatter_deg_per_tick"):
        assert isinstance(data[key], float), key
    bad = [v for v in numbers(data) if not math.isfinite(v)]
    assert not bad, f"non-finite numbers in the summary: {bad}"
    assert all(v >= 0.0 for v in data["rmse_mm"].values())
    assert data["sim_seconds"] == pytest.approx(seconds, abs=DT + 1e-9)
    assert data["wall_seconds"] > 0.0
    settings = data["settings"]
    for key in ("controller", "plant", "gains", "seed"):
        assert key in settings, f"settings lack {key}"
    assert list(settings["gains"]) == list(DEFAULT_GAINS), "gains by paper names, in order"


# ---------------------------------------------------------------- end to end (processes)


def test_sim_circle_json_contract(tmp_path: Path) -> None:
    done = run_gcs("sim", "circle", "--json", "--duration", "6", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    lines = done.stdout.splitlines()
    assert len(lines) == 1, "stdout must be exactly one JSON object, on one line"
    data = json.loads(done.stdout)
    assert_summary_contract(data, "circle", 6.0)
    settings = data["settings"]
    assert settings["controller"] == "smc"
    assert settings["plant"] == "autopilot"
    assert settings["seed"] == 0
    assert settings["gains"] == DEFAULT_GAINS


def test_sim_step_json_has_step_response(tmp_path: Path) -> None:
    done = run_gcs("sim", "step", "--json", "--duration", "5", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    assert_summary_contract(data, "step", 5.0)
    for key in ("rise_time_s", "settle_time_s"):
        assert set(data[key]) == {"x", "y"}, key
        for axis in "xy":
            value = data[key][axis]
            assert isinstance(value, float) and 0.0 < value < 5.0, (key, axis, value)
    for axis in "xy":
        assert data["settle_time_s"][axis] >= data["rise_time_s"][axis]


def test_sim_prints_a_readable_table_without_json(tmp_path: Path) -> None:
    done = run_gcs("sim", "hover", "--duration", "2", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("scenario hover")
    assert "RMSE x / y / z" in done.stdout
    with pytest.raises(json.JSONDecodeError):
        json.loads(done.stdout)


@pytest.mark.parametrize(
    "args",
    [
        ("sim", "hover", "--set", "lambda_x=-1"),
        ("fly",),
        ("sim", "circle", "--radius", "-1"),
        (
            "controller",
            "--vehicle",
            "v",
            "--no-bus",
            "--plant",
            "mavlink",
            "--mavlink",
            "udpout:127.0.0.1:9",
            "--plant-option",
            "gust",
        ),
    ],
    ids=["bad-gain", "unknown-command", "bad-radius", "sim-force-on-hardware"],
)
def test_bad_input_in_a_real_process(tmp_path: Path, args: tuple[str, ...]) -> None:
    done = run_gcs(*args, cwd=tmp_path)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert len(done.stderr.splitlines()) == 1, done.stderr
    assert done.stderr.startswith("gcs")
    assert done.stdout == ""


def test_help_exits_zero(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status, out, _ = run_main(["--help"], capsys)
    assert status == 0
    assert "sim" in out and "bench" in out
    done = run_gcs("sim", "--help", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "usage: gcs sim" in done.stdout
    assert "--waypoints" in done.stdout


def test_python_dash_m_gcs_is_the_console_script(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "gcs", "logs", "calibrate", str(tmp_path / "none.mcap")],
        capture_output=True, text=True, timeout=60, check=False, cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])},
    )  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.strip() == f"gcs: error: {tmp_path / 'none.mcap'}: no such file"


@pytest.mark.slow
def test_bench_core_quick_json(tmp_path: Path) -> None:
    done = run_gcs(
        "bench", "core", "--quick", "--json", "--no-interpreted", cwd=tmp_path, timeout=600
    )
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    # Presence and positivity only: timings on shared machines are not assertable.
    figures = {
        "controller_step.smc.median_us": data["controller_step"]["smc"]["median_us"],
        "plant_tick.autopilot.median_us": data["plant_tick"]["autopilot"]["median_us"],
        "plugin_step.guarded.median_us": data["plugin_step"]["guarded"]["median_us"],
        "sim_circle.compiled_loop.median_x_real_time": data["sim_circle"]["compiled_loop"][
            "median_x_real_time"
        ],
    }
    for name, value in figures.items():
        assert isinstance(value, float) and math.isfinite(value) and value > 0.0, name
    assert "interpreted" not in data


# ---------------------------------------------------------------- determinism and gains


def test_same_seed_same_numbers_other_seed_other_numbers(
    capsys: pytest.CaptureFixture[str],
) -> None:
    a = sim_json(capsys, "hover", "--duration", "3", "--seed", "7")
    b = sim_json(capsys, "hover", "--duration", "3", "--seed", "7")
    c = sim_json(capsys, "hover", "--duration", "3", "--seed", "8")
    assert without_wall_time(a) == without_wall_time(b)
    assert a["settings"]["seed"] == 7 and c["settings"]["seed"] == 8
    assert a["rmse_mm"] != c["rmse_mm"]
    assert a["chatter_deg_per_tick"] != c["chatter_deg_per_tick"]


def test_small_epsilon_chatters(capsys: pytest.CaptureFixture[str]) -> None:
    """Fig 6: with ε = 1e-3 the smoothed sign(s) is nearly a relay, and the command chatters."""
    smooth = sim_json(capsys, "hover", "--duration", "5")
    sharp = sim_json(capsys, "hover", "--duration", "5", "--set", "epsilon=0.001")
    assert sharp["settings"]["gains"]["epsilon"] == 0.001
    assert sharp["chatter_deg_per_tick"] > 3.0 * smooth["chatter_deg_per_tick"]


def test_set_is_reflected_in_settings(capsys: pytest.CaptureFixture[str]) -> None:
    data = sim_json(
        capsys,
        "hover",
        "--duration",
        "1",
        "--set",
        "lambda_x=3",
        "--set",
        "sigma_y=0.7",
        "--set",
        "xy_drag=printed",
    )
    gains = data["settings"]["gains"]
    assert gains == {**DEFAULT_GAINS, "lambda_x": 3.0, "sigma_y": 0.7}
    assert data["settings"]["options"]["xy_drag"] == "printed"


@pytest.mark.parametrize(
    "text",
    ["lambda_x = 3.0\nsigma_z = 2\n", "[gains]\nlambda_x = 3.0\nsigma_z = 2\n"],
    ids=["flat", "gains-table"],
)
def test_gains_file(tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str) -> None:
    path = tmp_path / "gains.toml"
    path.write_text(text, encoding="utf-8")
    data = sim_json(capsys, "hover", "--duration", "1", "--gains", str(path))
    assert data["settings"]["gains"] == {**DEFAULT_GAINS, "lambda_x": 3.0, "sigma_z": 2.0}


def test_set_overrides_gains_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "gains.toml"
    path.write_text("[gains]\nlambda_x = 3.0\n[options]\ntilt_max_deg = 20\n", encoding="utf-8")
    data = sim_json(capsys, "hover", "--duration", "1", "--gains", str(path), "--set", "lambda_x=4")
    assert data["settings"]["gains"]["lambda_x"] == 4.0
    assert data["settings"]["options"]["tilt_max_deg"] == 20.0


# ---------------------------------------------------------------- files in and out


@pytest.mark.parametrize(
    ("suffix", "text"),
    [("toml", WAYPOINTS_TOML), ("json", WAYPOINTS_JSON), ("csv", WAYPOINTS_CSV)],
)
def test_waypoints_scenario(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], suffix: str, text: str
) -> None:
    path = tmp_path / f"route.{suffix}"
    path.write_text(text, encoding="utf-8")
    data = sim_json(capsys, "waypoints", "--waypoints", str(path))
    assert_summary_contract(data, "waypoints", 4.0)
    # The spline is smooth and slow: the vehicle follows it to within a few cm.
    assert data["max_error_mm"] < 100.0


def test_csv_has_header_and_one_row_per_tick(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "run.csv"
    status, out, err = run_main(["sim", "circle", "--duration", "2", "--csv", str(path)], capsys)
    assert status == 0, err
    assert "RMSE" in out
    with path.open(newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    assert header[0] == "t"
    for column in ("x", "y", "z", "x_d", "y_d", "z_d", "cmd_phi", "cmd_theta", "cmd_thrust_n"):
        assert column in header, column
    ticks = round(2.0 / DT) + 1  # t = 0, T, ..., 2 s
    assert len(body) == ticks
    assert all(len(row) == len(header) for row in body)
    t = [float(row[0]) for row in body]
    assert t[0] == 0.0
    assert t[-1] == pytest.approx(2.0, abs=1e-6)
    assert all(b - a == pytest.approx(DT, abs=1e-6) for a, b in itertools.pairwise(t))
    assert all(math.isfinite(float(v)) for row in body for v in row)
    x_d = header.index("x_d")
    assert float(body[0][x_d]) == pytest.approx(0.5)  # circle starts at (R, 0, h)


@pytest.mark.skipif(not HAS_MATPLOTLIB, reason="matplotlib is not installed")
def test_plot_writes_png(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "run.png"
    status, _, err = run_main(["sim", "hover", "--duration", "1", "--plot", str(path)], capsys)
    assert status == 0, err
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"plot written to {path.resolve()}" in err


@pytest.mark.skipif(HAS_MATPLOTLIB, reason="matplotlib is installed")
def test_plot_without_matplotlib_is_a_clean_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    status, out, err = run_main(
        ["sim", "hover", "--duration", "1", "--plot", str(tmp_path / "run.png")], capsys
    )
    assert status == 2
    assert out == ""
    assert len(err.splitlines()) == 1 and err.startswith("gcs")
    assert "matplotlib" in err and "--plot" in err


# ---------------------------------------------------------------- bad input

# (argv, words the one-line message must contain). "{tmp}" is the test's own directory,
# which is also the working directory, so relative names resolve there.
BAD_INPUTS: list[Any] = [
    pytest.param(["sim", "nosuch"], ["scenario", "nosuch"], id="unknown-scenario"),
    pytest.param(["sim"], ["scenario"], id="no-scenario"),
    pytest.param(["sim", "hover", "--set", "lambda_x=-1"], ["lambda_x"], id="lambda-negative"),
    pytest.param(["sim", "hover", "--set", "lambda_x=nan"], ["lambda_x"], id="lambda-nan"),
    pytest.param(["sim", "hover", "--set", "lambda_x=abc"], ["lambda_x"], id="lambda-text"),
    pytest.param(["sim", "hover", "--set", "sigma_x=-0.1"], ["sigma_x"], id="sigma-negative"),
    pytest.param(["sim", "hover", "--set", "epsilon=0"], ["epsilon"], id="epsilon-zero"),
    pytest.param(["sim", "hover", "--set", "nosuch=1"], ["nosuch"], id="unknown-gain"),
    pytest.param(["sim", "hover", "--set", "lambda_x"], ["lambda_x", "--set"], id="set-no-eq"),
    pytest.param(["sim", "hover", "--set", "=1"], ["--set"], id="set-no-name"),
    pytest.param(["sim", "hover", "--set", "xy_drag=bogus"], ["xy_drag"], id="xy-drag-mode"),
    pytest.param(["sim", "hover", "--set", "z_drag=maybe"], ["z_drag"], id="z-drag-word"),
    pytest.param(["sim", "hover", "--set", "tilt_max_deg=90"], ["tilt_max_deg"], id="tilt-90"),
    pytest.param(["sim", "hover", "--set", "thrust_max=0.5"], ["thrust_max"], id="thrust-max"),
    pytest.param(["sim", "circle", "--radius", "-1"], ["radius"], id="radius-negative"),
    pytest.param(["sim", "circle", "--radius", "nan"], ["radius"], id="radius-nan"),
    pytest.param(["sim", "circle", "--period", "0"], ["period"], id="period-zero"),
    pytest.param(
        ["sim", "circle", "--radius", "50", "--period", "1"],
        ["infeasible", "speed", "--force"],
        id="circle-infeasible",
    ),
    pytest.param(["sim", "circle", "--laps", "0"], ["laps"], id="laps-zero"),
    pytest.param(["sim", "circle", "--laps", "1.5"], ["laps"], id="laps-fraction"),
    pytest.param(["sim", "hover", "--duration", "-5"], ["duration"], id="duration-hover"),
    pytest.param(["sim", "circle", "--duration", "-5"], ["duration"], id="duration-circle"),
    pytest.param(["sim", "fig7", "--duration", "2"], ["duration"], id="duration-fig7-short"),
    pytest.param(["sim", "hover", "--height", "-1"], ["height"], id="height-underground"),
    pytest.param(["sim", "step", "--step-x", "100"], ["step"], id="step-too-far"),
    pytest.param(["sim", "hover", "--noise-mm", "-1"], ["noise-mm"], id="noise-mm-negative"),
    pytest.param(["sim", "hover", "--noise-mrad", "-1"], ["noise-mrad"], id="noise-mrad-negative"),
    pytest.param(["sim", "hover", "--dropout", "2"], ["dropout"], id="dropout-above-one"),
    pytest.param(["sim", "hover", "--latency-ticks", "999"], ["latency-ticks"], id="latency"),
    pytest.param(["sim", "hover", "--seed", "-1"], ["seed"], id="seed-negative"),
    pytest.param(["sim", "hover", "--controller", "lqr"], ["controller"], id="controller"),
    pytest.param(["sim", "hover", "--plant", "jet"], ["plant"], id="plant"),
    pytest.param(["sim", "hover", "--wind", "1,2"], ["wind"], id="wind-two"),
    pytest.param(["sim", "hover", "--wind", "1,2,nan"], ["wind"], id="wind-nan"),
    pytest.param(["sim", "hover", "--wind", "100,0,0"], ["wind"], id="wind-too-strong"),
    pytest.param(["sim", "hover", "--eval-from", "1.5"], ["eval-from"], id="eval-from"),
    pytest.param(
        ["sim", "hover", "--gains", "missing.toml"], ["--gains", "missing"], id="gains-missing"
    ),
    pytest.param(["sim", "hover", "--gains", "{tmp}"], ["--gains"], id="gains-directory"),
    pytest.param(
        ["sim", "hover", "--gains", "{tmp}/syntax.toml"], ["gains", "TOML"], id="gains-toml"
    ),
    pytest.param(["sim", "hover", "--gains", "{tmp}/unknown.toml"], ["nosuch"], id="gains-unknown"),
    pytest.param(["sim", "hover", "--gains", "{tmp}/text.toml"], ["lambda_x"], id="gains-text"),
    pytest.param(["sim", "hover", "--gains", "{tmp}/list.toml"], ["xy_drag"], id="gains-list"),
    pytest.param(
        ["sim", "hover", "--gains", "{tmp}/huge.toml"], ["lambda_x", "too large"], id="gains-huge"
    ),
    pytest.param(["sim", "hover", "--gains", "{tmp}/deep.toml"], ["nests"], id="gains-deep"),
    pytest.param(
        ["sim", "waypoints", "--waypoints", "{tmp}/deep.json"], ["nests"], id="waypoints-deep"
    ),
    pytest.param(
        [
            "controller",
            "--vehicle",
            "c1",
            "--no-bus",
            "--clock",
            "sim",
            "--scenario",
            "circle",
            "--radius",
            "3",
            "--period",
            "1",
        ],
        ["infeasible", "--force"],
        id="controller-scenario-infeasible",
    ),
    pytest.param(
        ["sim", "waypoints", "--waypoints", "{tmp}/missing.toml"],
        ["--waypoints", "missing"],
        id="waypoints-missing",
    ),
    pytest.param(
        ["sim", "waypoints", "--waypoints", "{tmp}/decreasing.toml"],
        ["waypoint 2", "t must"],
        id="waypoints-decreasing",
    ),
    pytest.param(
        ["sim", "waypoints", "--waypoints", "{tmp}/route.txt"], ["--waypoints"], id="waypoints-ext"
    ),
    pytest.param(["sim", "waypoints"], ["--waypoints"], id="waypoints-not-given"),
    pytest.param(
        ["sim", "circle", "--waypoints", "{tmp}/route.toml"],
        ["--waypoints"],
        id="waypoints-wrong-scenario",
    ),
    pytest.param(
        ["sim", "hover", "--duration", "1", "--csv", "{tmp}/no/such/dir/run.csv"],
        ["--csv"],
        id="csv-unwritable",
    ),
    pytest.param(["fly"], ["command", "fly"], id="unknown-command"),
    pytest.param(["bench", "nosuch"], ["nosuch"], id="bench-unknown"),
]


@pytest.fixture
def bad_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.chdir(tmp_path)
    files = {
        "syntax.toml": "lambda_x = \n",
        "unknown.toml": "[gains]\nnosuch = 1.0\n",
        "text.toml": '[gains]\nlambda_x = "fast"\n',
        "list.toml": "[options]\nxy_drag = [1]\n",
        "huge.toml": "lambda_x = " + "9" * 400 + "\n",
        "deep.toml": "a = " + "[" * 5000 + "]" * 5000 + "\n",
        "deep.json": '{"waypoints": ' + "[" * 5000 + "]" * 5000 + "}",
        "decreasing.toml": DECREASING_TOML,
        "route.toml": WAYPOINTS_TOML,
        "route.txt": WAYPOINTS_TOML,
    }
    for name, text in files.items():
        (tmp_path / name).write_text(text, encoding="utf-8")
    return tmp_path


@pytest.mark.parametrize(("argv", "words"), BAD_INPUTS)
def test_bad_input_is_one_line_and_exit_2(
    bad_files: Path, capsys: pytest.CaptureFixture[str], argv: list[str], words: list[str]
) -> None:
    argv = [a.replace("{tmp}", str(bad_files)) for a in argv]
    status, out, err = run_main(argv, capsys)
    assert status == 2, f"exit status {status}; stdout {out[:200]!r}"
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got {lines!r}"
    assert err.endswith("\n")
    assert lines[0].startswith("gcs"), lines[0]
    for word in words:
        assert word in lines[0], f"{word!r} not named in {lines[0]!r}"
    assert out == "", "nothing on stdout after an error"


def test_force_flies_an_infeasible_trajectory_with_warnings(
    capsys: pytest.CaptureFixture[str],
) -> None:
    argv = ["sim", "circle", "--radius", "2", "--period", "2", "--laps", "1", "--json", "--force"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "warning" in captured.err and "tilt" in captured.err
    assert json.loads(captured.out)["scenario"] == "circle"


@pytest.mark.skipif(not HAS_MATPLOTLIB, reason="matplotlib is not installed")
def test_the_plot_uses_the_uis_colours(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The PNG draws the vehicle in the browser plots' colour and the reference in theirs."""
    import numpy as np
    from PIL import Image

    from gcs.core import palette
    from gcs.ui.plots import PLOT_SPECS

    title, series = PLOT_SPECS[0]
    assert title == "x / xd (m)"
    assert [s[3] for s in series] == [palette.MEASURED, palette.REFERENCE]
    path = tmp_path / "circle.png"
    status, _, err = run_main(["sim", "circle", "--duration", "2", "--plot", str(path)], capsys)
    assert status == 0, err
    with Image.open(path) as im:
        top = np.asarray(im.convert("RGB"))[: im.height // 5]  # the x / x_d axes only
    for colour in (palette.MEASURED, palette.REFERENCE):
        rgb = np.array([int(colour[i : i + 2], 16) for i in (1, 3, 5)])
        near = np.all(np.abs(top.astype(int) - rgb) <= 12, axis=-1).sum()
        assert near > 200, f"{colour}: {near} pixels in the x plot"

"""Identification recovers known eq 13 coefficients, from arrays and from real flight logs."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.cli import main
from gcs.core.identify import fit_attitude, predict_attitude, simulate_attitude
from gcs.core.trajectories import Identification, check_feasibility
from gcs.core.vehicle_model import PAPER_MODEL, AttitudeAxis, VehicleModel
from gcs.tune import flight_data_from_log
from gcs.tune._logdata import airborne_stretch

DT = 1.0 / 120.0
# Eq 13's printed coefficients, each moved by up to ±30 %, and command delays of 2 and 1
# ticks: the acceptance test's plant.
_SCALED = PAPER_MODEL.perturbed(
    {
        "roll_damping": 1.3,
        "roll_stiffness": 0.7,
        "roll_input": 1.25,
        "pitch_damping": 0.75,
        "pitch_stiffness": 1.3,
        "pitch_input": 0.7,
    }
)
PERTURBED = dataclasses.replace(
    _SCALED,
    roll=dataclasses.replace(_SCALED.roll, delay_ticks=2),
    pitch=dataclasses.replace(_SCALED.pitch, delay_ticks=1),
)


def test_a_step_settles_at_the_dc_gain_after_the_delay() -> None:
    axis = AttitudeAxis(wn=15.0, zeta=0.8, dc_gain=0.7, delay_ticks=3)
    u = np.full(600, 0.1)
    y = simulate_attitude(axis, u, DT, start=(0.0, 0.0))
    assert np.all(y[:4] == 0.0) and y[4] > 0.0  # held one tick, then three of delay
    assert y[-1] == pytest.approx(0.07, rel=1e-6)


def test_the_paper_model_is_eq_13() -> None:
    damping, stiffness, gain = PAPER_MODEL.roll.eq13
    assert (damping, stiffness, gain) == pytest.approx((45.83, 414.53, 277.32))
    assert PAPER_MODEL.pitch.dc_gain == pytest.approx(183.62 / 252.15)
    assert VehicleModel.from_toml(PERTURBED.to_toml(header="x")) == PERTURBED


@pytest.mark.slow
@settings(max_examples=5)
@given(
    wn=st.floats(12.0, 30.0),
    zeta=st.floats(0.6, 1.6),
    gain=st.floats(0.4, 1.2),
    delay=st.integers(0, 4),
    seed=st.integers(0, 2**32 - 1),
)
def test_an_open_loop_fit_recovers_the_axis(
    wn: float, zeta: float, gain: float, delay: int, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    # A random held command (a step every 0.1 s for 6 s) and 0.3 mrad of noise.
    u = np.repeat(rng.uniform(-0.05, 0.05, 60), 12)
    truth = AttitudeAxis(wn=wn, zeta=zeta, dc_gain=gain, delay_ticks=delay)
    y = simulate_attitude(truth, u, DT, start=(0.0, 0.0)) + rng.normal(0.0, 3e-4, u.size)
    axis, fit = fit_attitude(y, u, DT, max_delay=6)
    assert axis.delay_ticks == delay
    assert axis.wn == pytest.approx(wn, rel=0.05)
    assert axis.zeta == pytest.approx(zeta, rel=0.05)
    assert axis.dc_gain == pytest.approx(gain, rel=0.05)
    assert fit.r2 > 0.95


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_drifting_attitude_offset_is_left_out_of_the_fit(seed: int) -> None:
    # PX4 SIH's axis as identified (docs/hardware.md), and the angle offset of an
    # autopilot holding its own, slowly drifting estimate (0.03 rad at 0.04-0.09 Hz).
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.uniform(-0.05, 0.05, 200), 12)
    truth = AttitudeAxis(wn=9.7, zeta=0.85, dc_gain=0.9, delay_ticks=7)
    t = np.arange(u.size) * DT
    drift = 0.02 * np.sin(2 * np.pi * 0.04 * t + 1.0) + 0.01 * np.sin(2 * np.pi * 0.09 * t)
    y = simulate_attitude(truth, u, DT, start=(0.0, 0.0)) + drift + rng.normal(0, 3e-4, u.size)
    axis, fit = fit_attitude(y, u, DT)
    assert axis.delay_ticks == 7
    for key in ("wn", "zeta", "dc_gain"):
        assert getattr(axis, key) == pytest.approx(getattr(truth, key), rel=0.05), key
    assert fit.r2 > 0.95
    # Unfiltered, the fit explains the drift instead (each seed misses by over 5 %).
    bent, _ = fit_attitude(y, u, DT, highpass_hz=0.0)
    assert any(
        getattr(bent, k) != pytest.approx(getattr(truth, k), rel=0.05)
        for k in ("wn", "zeta", "dc_gain")
    )


def test_a_few_ticks_missing_from_a_log_do_not_split_the_stretch() -> None:
    assert airborne_stretch([]) == (0, 0)
    assert airborne_stretch([5]) == (0, 1)
    # 12 missing ticks are bridged, 13 split; the longest by ticks spanned wins.
    assert airborne_stretch([1, 2, 3, 16, 17]) == (0, 5)
    assert airborne_stretch([1, 2, 3, 17, 18]) == (0, 3)
    assert airborne_stretch([1, 2, 40, 41, 42]) == (2, 5)
    assert airborne_stretch([1, 5, 9, 30, 31]) == (0, 3)


def test_the_manoeuvre_is_short_small_and_feasible() -> None:
    traj = Identification()
    assert traj.duration < 60.0
    rows = traj.sample(np.arange(0.0, traj.duration, DT))
    tilt = np.degrees(np.arctan(np.hypot(rows[:, 6], rows[:, 7]) / 9.8))
    assert tilt.max() < 10.0
    assert np.abs(rows[:, 0:2]).max() < 0.2  # m from the hover point
    assert np.abs(rows[-1, 0:9]).max() < 1e-9 + 1.0 and np.allclose(rows[-1, 3:9], 0.0)
    assert check_feasibility(traj, tilt_max_rad=np.radians(30.0)) == []


def _fly_log(folder: Path, model: Path, seed: int) -> Path:
    """The manoeuvre flown by `gcs controller` on the sim clock, recorded to MCAP."""
    code = main(
        ["controller", "--vehicle", "id1", "--no-bus", "--clock", "sim", "--scenario", "ident",
         "--model", str(model), "--seed", str(seed), "--log-dir", str(folder), "--json"]
    )  # fmt: skip
    assert code == 0
    return next(folder.glob("*-flight.mcap"))


@pytest.mark.slow
def test_identify_recovers_a_perturbed_plant_from_its_flight_log(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plant = tmp_path / "plant.toml"
    plant.write_text(PERTURBED.to_toml(), encoding="utf-8")
    log = _fly_log(tmp_path / "a", plant, seed=1)
    capsys.readouterr()
    out = tmp_path / "vehicle.toml"
    assert main(["identify", str(log), "--json", "--out", str(out)]) == 0
    found = json.loads(capsys.readouterr().out)
    for name in ("roll", "pitch"):
        want: AttitudeAxis = getattr(PERTURBED, name)
        got = found["attitude"][name]
        assert got["delay_ticks"] == want.delay_ticks
        for key in ("wn", "zeta", "dc_gain"):
            assert got[key] == pytest.approx(getattr(want, key), rel=0.05), (name, key)
        assert got["r2"] >= 0.95
    for name in ("x", "y"):
        assert set(found["translation"][name]) >= {"gain", "drag", "bias"}
    model = VehicleModel.from_toml(out.read_text(encoding="utf-8"))
    # Eq 13's own coefficients, too: the damping, stiffness and input terms.
    for name in ("roll", "pitch"):
        got_eq13 = getattr(model, name).eq13
        assert got_eq13 == pytest.approx(getattr(PERTURBED, name).eq13, rel=0.05)
    # A held-out flight (other noise) is predicted by the identified model.
    held_out, _ = flight_data_from_log(_fly_log(tmp_path / "b", plant, seed=2))
    for j, name in ((3, "roll"), (4, "pitch")):
        axis = getattr(model, name)
        r2 = predict_attitude(
            axis, held_out.pose[:, j], held_out.command[:, j - 3], held_out.dt,
            valid=held_out.valid,
        )  # fmt: skip
        assert r2 >= 0.95, name
    # The model file flies in `gcs sim`.
    capsys.readouterr()
    assert main(["sim", "ident", "--model", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["settings"]["plant"] == "identified"


def test_cli_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["identify", str(tmp_path / "none.mcap")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no such file" in err
    assert main(["identify", "x.mcap", "--max-delay", "99"]) == 2
    assert "--max-delay" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("[attitude.roll]\nwn = -1\n", encoding="utf-8")
    assert main(["sim", "hover", "--model", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "wn must be in (0, 200]" in err
    assert main(["sim", "hover", "--model", str(bad), "--plant", "full"]) == 2
    assert "--model flies the identified plant" in capsys.readouterr().err

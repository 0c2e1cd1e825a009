"""Identification through MAVLink: the emulator's perturbed model and its thrust map come
back from flight logs recorded over UDP loopback, and the thrust-map fit on known data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gcs.cli import main
from gcs.core.identify import FlightData, fit_thrust_map, predict_attitude
from gcs.core.vehicle_model import AttitudeAxis, VehicleModel
from gcs.tune import flight_data_from_log
from tests.tune.test_identify import _SCALED

DT = 1.0 / 120.0
G = 9.8


def _vertical_flight(
    throttle: np.ndarray, *, hover: float, exponent: float, drag: float, seed: int
) -> FlightData:
    """A level vehicle flying the z row of eq 11 under a known thrust map (semi-implicit
    Euler in 10 substeps a tick), its height measured with 0.3 mm of noise."""
    z, vz = 1.0, 0.0
    heights = np.empty(throttle.size)
    for i, thr in enumerate(throttle):
        for _ in range(10):
            vz += (G * (thr / hover) ** exponent - drag * vz - G) * DT / 10
            z += vz * DT / 10
        heights[i] = z
    rng = np.random.default_rng(seed)
    pose = np.zeros((throttle.size, 6))
    pose[:, 2] = heights + rng.normal(0.0, 3e-4, throttle.size)
    return FlightData(
        dt=DT,
        pose=pose,
        valid=np.ones(throttle.size, dtype=bool),
        command=np.zeros((throttle.size, 5)),
        hover_thrust=4.9,
        throttle=throttle,
    )


@pytest.mark.parametrize(("hover", "exponent"), [(0.45, 1.0), (0.6, 1.6), (0.35, 0.7)])
def test_a_known_thrust_map_is_recovered(hover: float, exponent: float) -> None:
    # A climb-and-sink flight: the throttle swings ±25 % about hover at 0.3-1.1 Hz.
    t = np.arange(2400) * DT
    swing = 0.15 * np.sin(2 * np.pi * 0.3 * t) + 0.1 * np.sin(2 * np.pi * 1.1 * t + 1.0)
    throttle = hover * (1.0 + swing)
    data = _vertical_flight(throttle, hover=hover, exponent=exponent, drag=0.74, seed=1)
    fit = fit_thrust_map(data, exponent=None)
    assert fit.values["hover_throttle"] == pytest.approx(hover, rel=0.01)
    assert fit.values["exponent"] == pytest.approx(exponent, rel=0.05)
    assert fit.values["drag"] == pytest.approx(0.74, abs=0.15)
    assert fit.values["weight_n"] == 4.9
    assert fit.r2 > 0.95
    # Held at the true exponent, the hover throttle is as good; at a wrong one it is not.
    held = fit_thrust_map(data, exponent=exponent)
    assert held.values["hover_throttle"] == pytest.approx(hover, rel=0.01)
    assert held.values["exponent"] == exponent and held.ci95["exponent"] == 0.0


def test_a_flight_without_a_throttle_has_no_thrust_map() -> None:
    data = _vertical_flight(np.full(300, 0.5), hover=0.5, exponent=1.0, drag=0.0, seed=0)
    with pytest.raises(ValueError, match="never moved"):
        fit_thrust_map(data)
    bare = FlightData(
        dt=DT, pose=data.pose, valid=data.valid, command=data.command, hover_thrust=4.9
    )
    with pytest.raises(ValueError, match="no throttle"):
        fit_thrust_map(bare)


def test_flag_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[attitude.pitch]\nzeta = 0\n", encoding="utf-8")
    assert main(["vehicle-emulator", "--listen", "udpin:127.0.0.1:9", "--model", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--model" in err and "zeta must be in (0, 10]" in err
    for value in ("7", "nan", "x"):
        assert main(["identify", "x.mcap", "--thrust-exponent", value]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "--thrust-exponent must be" in err


@pytest.mark.slow
def test_identify_recovers_the_emulator_model_through_mavlink(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The emulator flies eq 13 moved by up to ±30 % (the sim acceptance test's plant,
    # no delay of its own) with 0.3 mm / 0.3 mrad of pose noise, and needs a throttle of
    # 0.45 to hover; the controller is told 0.5. Two flights: one fitted, one held out.
    from gcs.bench.identify_mavlink import fly_ident_flights

    plant = tmp_path / "plant.toml"
    plant.write_text(_SCALED.to_toml(), encoding="utf-8")
    logs = fly_ident_flights(tmp_path / "logs", model=plant, flights=2, seed=1, hover_throttle=0.45)
    assert len(logs) == 2, logs
    capsys.readouterr()
    out = tmp_path / "vehicle.toml"
    assert main(["identify", str(logs[0]), "--json", "--out", str(out)]) == 0
    found = json.loads(capsys.readouterr().out)
    print(f"\nidentified: {json.dumps(found)}")
    for name in ("roll", "pitch"):
        want: AttitudeAxis = getattr(_SCALED, name)
        got = found["attitude"][name]
        for key in ("wn", "zeta", "dc_gain"):
            assert got[key] == pytest.approx(getattr(want, key), rel=0.05), (name, key)
        # The link's own delay: the setpoint's trip and the emulator's tick phase.
        assert 0.0 <= got["delay_fit_ticks"] <= 3.0
        assert got["r2"] >= 0.95
    model = VehicleModel.from_toml(out.read_text(encoding="utf-8"))
    for name in ("roll", "pitch"):
        assert getattr(model, name).eq13 == pytest.approx(getattr(_SCALED, name).eq13, rel=0.05)
    # The thrust map: the vehicle's true hover throttle, not the one the controller flew.
    thrust = found["thrust_map"]
    assert thrust["hover_throttle"] == pytest.approx(0.45, abs=0.01), thrust
    assert thrust["exponent"] == 1.0 and thrust["weight_n"] == pytest.approx(4.9)
    assert model.thrust is not None and model.thrust.hover_throttle == pytest.approx(
        thrust["hover_throttle"]
    )
    held_out, _ = flight_data_from_log(logs[1])
    for j, name in ((3, "roll"), (4, "pitch")):
        r2 = predict_attitude(
            getattr(model, name), held_out.pose[:, j], held_out.command[:, j - 3],
            held_out.dt, valid=held_out.valid,
        )  # fmt: skip
        print(f"held-out {name} R2 {r2:.4f}")
        assert r2 >= 0.95, name

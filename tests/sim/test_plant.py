"""The plant integrator: RK4 accuracy, zero-order hold, ground contact, wind."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.sim.plant import SimPlant

DT = 1.0 / 120.0


def _commands(ticks: int) -> np.ndarray:
    k = np.arange(ticks)
    cmd = np.zeros((ticks, 5))
    cmd[:, 0] = 0.2 * np.sin(0.9 * k * DT)
    cmd[:, 1] = 0.25 * np.sin(1.3 * k * DT + 0.4)
    cmd[:, 2] = 0.5
    cmd[:, 3] = 4.9 * (1.0 + 0.2 * np.sin(2.0 * k * DT))
    cmd[:, 4] = 0.002 * np.cos(k * DT)
    return cmd


@pytest.mark.parametrize("model", ["autopilot", "identified", "full"])
def test_rk4_ten_substeps_matches_a_fine_reference(model: str) -> None:
    ticks = 600
    cmd = _commands(ticks)
    start = np.zeros(12)
    start[2] = 5.0
    fine = SimPlant(model, ground=False, substeps=400)  # type: ignore[arg-type]
    ours = SimPlant(model, ground=False)  # type: ignore[arg-type]
    fine.reset(start)
    ours.reset(start)
    for k in range(ticks):
        fine.step(cmd[k], DT)
        ours.step(cmd[k], DT)
    # 5 s of aggressive manoeuvring: RK4 at h = 0.83 ms stays well under a micrometre.
    assert np.max(np.abs(ours.state[0:3] - fine.state[0:3])) < 1e-6
    assert np.max(np.abs(ours.state[6:9] - fine.state[6:9])) < 1e-6


def test_free_fall_is_exact() -> None:
    p = SimPlant("autopilot", ground=False)
    p.vehicle = p.vehicle  # Table I drag 0.37 kg/s: use the analytic solution with drag
    start = np.zeros(12)
    start[2] = 10.0
    p.reset(start)
    for _ in range(120):
        p.step(np.zeros(5), DT)
    c = 0.37 / 0.5
    t = 1.0
    z = 10.0 - 9.8 / c * t + 9.8 / c**2 * (1 - math.exp(-c * t))
    assert p.state[2] == pytest.approx(z, abs=1e-9)


def test_vehicle_rests_takes_off_and_lands_on_the_ground() -> None:
    p = SimPlant("autopilot")
    p.reset(np.zeros(12))
    low = np.array([0, 0, 0, 0.49, 0])
    for _ in range(60):
        p.step(low, DT)
    np.testing.assert_allclose(p.state[0:6], 0.0)
    high = np.array([0, 0, 0, 6.0, 0])
    for _ in range(120):
        p.step(high, DT)
    assert p.state[2] > 0.5
    for _ in range(600):
        p.step(low, DT)
        assert p.state[2] >= 0.0
    assert p.state[2] == 0.0 and p.state[5] == 0.0


def test_wind_pushes_a_level_vehicle() -> None:
    p = SimPlant("autopilot", ground=False, wind=(0.37, 0.0, 0.0))
    start = np.zeros(12)
    start[2] = 1.0
    p.reset(start)
    for _ in range(1200):
        p.step(np.array([0, 0, 0, 4.9, 0]), DT)
    # Terminal speed: wind force = drag, 0.37 N / 0.37 kg/s = 1 m/s.
    assert p.state[3] == pytest.approx(1.0, abs=1e-3)


@pytest.mark.parametrize(
    ("kw", "needle"),
    [
        ({"model": "rotorcraft"}, "plant must be one of autopilot, identified, full"),
        ({"wind": (1.0, 2.0)}, "wind must have 3 components"),
        ({"wind": (1.0, math.nan, 0.0)}, "wind y must be in [-50, 50] N"),
        ({"substeps": 0}, "plant substeps"),
    ],
)
def test_plant_validation(kw: dict[str, object], needle: str) -> None:
    with pytest.raises(ValueError) as info:
        SimPlant(**kw)  # type: ignore[arg-type]
    assert needle in str(info.value)

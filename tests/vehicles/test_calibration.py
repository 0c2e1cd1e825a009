"""The hover-throttle estimate, on a hover flown by the emulator's model."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.core.layout import CMD_SIZE
from gcs.sim.plant import SimPlant
from gcs.vehicles.calibration import ThrustMap, estimate_hover_throttle


def test_recovers_the_true_hover_throttle_from_a_hover_flown_with_a_wrong_guess() -> None:
    truth = ThrustMap(weight=4.9, hover_throttle=0.36)  # the vehicle
    plant = SimPlant("autopilot", yaw_input="rate")
    s0 = np.zeros(12)
    s0[2] = 1.0
    plant.reset(s0)
    rng = np.random.default_rng(1)
    cmd = np.zeros(CMD_SIZE)
    dt = 1 / 120
    thr, az, phi, theta = [], [], [], []
    vz_prev = 0.0
    for _ in range(1200):
        s = plant.state
        # A hover loop on height that starts from the wrong guess (0.5): it flies anyway.
        throttle = 0.5 * (1 + 2.0 * (1.0 - s[2]) - 1.5 * s[5]) + rng.normal(0, 0.005)
        throttle = float(np.clip(throttle, 0.0, 1.0))
        cmd[0], cmd[1] = rng.normal(0, 0.01, 2)
        cmd[3] = truth.to_newtons(throttle)
        plant.step(cmd, dt)
        thr.append(throttle)
        az.append((plant.state[5] - vz_prev) / dt)
        vz_prev = plant.state[5]
        phi.append(plant.state[6])
        theta.append(plant.state[7])
    cal = estimate_hover_throttle(thr[240:], az[240:], phi[240:], theta[240:])
    assert cal.hover_throttle == pytest.approx(0.36, abs=0.01)
    assert cal.samples == 960


def test_too_few_samples_is_one_line() -> None:
    with pytest.raises(ValueError, match="at least 10 samples"):
        estimate_hover_throttle([0.5] * 3, [0.0] * 3, [0.0] * 3, [0.0] * 3)

"""V = ½s² decreases outside the boundary layer on the nominal model (§III)."""

from __future__ import annotations

import numpy as np

from gcs.core.controller import KernelController
from gcs.core.params import VehicleParams
from gcs.sim.plant import SimPlant

DT = 1.0 / 120.0


def _fly(axis: int, state0: np.ndarray, ticks: int = 240) -> np.ndarray:
    # Nominal model for z and ψ: the plant is exactly what eqs 15–16 assume (no z drag).
    vehicle = VehicleParams(Kftz=0.0)
    plant = SimPlant("autopilot", vehicle=vehicle, ground=False)
    plant.reset(state0)
    ctrl = KernelController("smc", vehicle=vehicle)
    ref = np.zeros(12)
    ref[2] = 1.0
    s = np.empty(ticks)
    for k in range(ticks):
        cmd, diag = ctrl.step(plant.state.copy(), ref)
        s[k] = diag[axis]
        plant.step(cmd, DT)
    return s


def _check_decrease(s: np.ndarray, epsilon: float, sigma: float) -> None:
    v = 0.5 * s * s
    outside = np.abs(s[:-1]) > 2 * epsilon
    assert outside.sum() > 10, "the run must start outside the boundary layer"
    assert np.all(np.diff(v)[outside] < 0.0)
    # ṡ = −σ sat(s) on the nominal model.
    s_dot = np.diff(s) / DT
    predicted = -sigma * s[:-1] / (np.abs(s[:-1]) + epsilon)
    np.testing.assert_allclose(s_dot[outside], predicted[outside], rtol=0.05, atol=0.02)


def test_z_surface_converges_as_lyapunov_predicts() -> None:
    state0 = np.zeros(12)
    state0[2] = 1.2  # s_z = 10·0.2 = 2, four times ε
    s = _fly(2, state0, ticks=480)
    _check_decrease(s, 0.5, 1.0)


def test_yaw_surface_converges_as_lyapunov_predicts() -> None:
    state0 = np.zeros(12)
    state0[2] = 1.0
    state0[8] = 1.0  # s_ψ = 2·1 = 2
    s = _fly(3, state0, ticks=480)
    _check_decrease(s, 0.5, 1.5)

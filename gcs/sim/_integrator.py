"""Fixed-step RK4 with zero-order hold on the command, and ground projection."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from gcs.core._jit import kernel
from gcs.core.models import derivative

FloatArray = npt.NDArray[np.float64]


@kernel
def rk4_tick(
    model: int,
    state: FloatArray,
    cmd: FloatArray,
    vp: FloatArray,
    fp: FloatArray,
    wind: FloatArray,
    yaw_input: int,
    ground: bool,
    dt: float,
    substeps: int,
) -> None:
    """Advances ``state`` in place by one tick ``dt`` (s) in ``substeps`` RK4 steps.

    The command is held constant over the tick (zero-order hold, as the autopilot holds
    the last setpoint). After each sub-step the vehicle is kept out of the ground: z ≥ 0,
    and a vehicle resting on it does not sink or slide.
    """
    n = state.shape[0]
    h = dt / substeps
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    tmp = np.empty(n)
    for _ in range(substeps):
        derivative(model, state, cmd, vp, fp, wind, yaw_input, ground, k1)
        for i in range(n):
            tmp[i] = state[i] + 0.5 * h * k1[i]
        derivative(model, tmp, cmd, vp, fp, wind, yaw_input, ground, k2)
        for i in range(n):
            tmp[i] = state[i] + 0.5 * h * k2[i]
        derivative(model, tmp, cmd, vp, fp, wind, yaw_input, ground, k3)
        for i in range(n):
            tmp[i] = state[i] + h * k3[i]
        derivative(model, tmp, cmd, vp, fp, wind, yaw_input, ground, k4)
        for i in range(n):
            state[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        if ground and state[2] < 0.0:
            state[2] = 0.0
            if state[5] < 0.0:
                state[5] = 0.0
            state[3] = 0.0
            state[4] = 0.0

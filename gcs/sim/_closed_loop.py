"""The compiled closed loop: mocap → estimator → controller → plant, tick after tick.

Everything open-loop (the reference at every tick, the noise, the dropouts) is drawn
beforehand with numpy, so the loop itself only runs the core's kernels.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from gcs.core._jit import kernel
from gcs.core.angles import wrap_angle
from gcs.core.controller import controller_step
from gcs.core.estimator import estimator_update
from gcs.core.layout import POSE_COLUMNS
from gcs.core.models import delayed_command
from gcs.sim._integrator import rk4_tick

FloatArray = npt.NDArray[np.float64]


@kernel
def _pose_at(history: FloatArray, k: int, state0: FloatArray, dt: float, out: FloatArray) -> None:
    """True pose at tick k; before t = 0, the initial state extrapolated backwards."""
    if k >= 0:
        for j in range(6):
            out[j] = history[k, POSE_COLUMNS[j]]
    else:
        for j in range(6):
            c = POSE_COLUMNS[j]
            out[j] = state0[c] + state0[c + 3] * k * dt


@kernel
def run_closed_loop(
    refs: FloatArray,
    noise: FloatArray,
    dropped: npt.NDArray[np.bool_],
    state0: FloatArray,
    plant_model: int,
    plant_vp: FloatArray,
    plant_fp: FloatArray,
    wind: FloatArray,
    yaw_input: int,
    ground: bool,
    substeps: int,
    ctrl_kind: int,
    gains: FloatArray,
    pid: FloatArray,
    options: FloatArray,
    ctrl_vp: FloatArray,
    integral: FloatArray,
    dt: float,
    latency: int,
    alpha: float,
    k_start: int,
    k_end: int,
    state: FloatArray,
    memory: FloatArray,
    truth: FloatArray,
    est: FloatArray,
    cmd: FloatArray,
    diag: FloatArray,
) -> None:
    """Flies ticks ``k_start`` to ``k_end − 1``; row k of each output is the value at
    t_k = k·dt.

    ``state`` (the true state at t_{k_start}) and ``memory`` (the estimator's) are carried
    in place, so a long run can be flown in chunks. At tick k the controller gets the
    mocap sample of t_{k−latency} (t_k with no latency), and its command is held until
    t_{k+1} (the identified plant feels φd and θd its delay later).
    """
    pose = np.empty(6)
    applied = np.empty(cmd.shape[1])
    for k in range(k_start, k_end):
        truth[k, :] = state
        _pose_at(truth, k - latency, state0, dt, pose)
        for j in range(6):
            pose[j] += noise[k, j]
        pose[5] = wrap_angle(pose[5])
        estimator_update(pose, not dropped[k], alpha, dt, memory, est[k])
        controller_step(
            ctrl_kind,
            est[k],
            refs[k],
            gains,
            pid,
            options,
            ctrl_vp,
            integral,
            dt,
            cmd[k],
            diag[k],
        )
        delayed_command(plant_model, plant_fp, cmd, k, applied)
        rk4_tick(
            plant_model,
            state,
            applied,
            plant_vp,
            plant_fp,
            wind,
            yaw_input,
            ground,
            dt,
            substeps,
        )

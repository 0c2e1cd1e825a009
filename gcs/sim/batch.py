"""Many closed loops in one compiled call: one scenario, N gain sets, N noise seeds.

``gcs tune sweep`` flies hundreds of runs that differ only in their gains and seed. Here
they advance in lock-step, tick by tick, over arrays of shape (N, …): the reference is
sampled once, and every cell's mocap sample, estimator, controller and plant step run in
one machine-code loop with no Python between ticks.

Each cell computes exactly what :func:`gcs.sim.runner.simulate` computes, in the same
order: the estimator and the controller are the core's own kernels, called per cell, and
the plant's RK4 is written out on scalars and inlined (no arrays and no calls between the
40 derivative evaluations of a tick, which is where the per-run loop spends most of its
time) with the same operations in the same order as
:func:`gcs.sim._integrator.rk4_tick`. The figures are bit-equal to ``gcs sim``'s; the
tests hold that.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import itertools
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from gcs.core import metrics
from gcs.core._jit import ieee_kernel, inline_kernel, kernel
from gcs.core.angles import wrap_angle
from gcs.core.controller import CONTROLLER_KINDS, controller_step
from gcs.core.estimator import ESTIMATOR_SIZE, estimator_init, estimator_update, lowpass_alpha
from gcs.core.law_state import LAW_STATE_SIZE
from gcs.core.layout import CMD_SIZE, DIAG_SIZE, POSE_COLUMNS, STATE_SIZE
from gcs.core.models import (
    AUTOPILOT_YAW_RATE_KP,
    MODEL_IDENTIFIED,
    P_G,
    P_IZ,
    P_KFAZ,
    P_KFTX,
    P_KFTY,
    P_KFTZ,
    P_MASS,
    YAW_INPUT_TORQUE,
    autopilot_attitude_accel,
    thrust_direction,
)
from gcs.core.vehicle_model import (
    M_PITCH_2ZWN,
    M_PITCH_DELAY,
    M_PITCH_KWN2,
    M_PITCH_WN2,
    M_ROLL_2ZWN,
    M_ROLL_DELAY,
    M_ROLL_KWN2,
    M_ROLL_WN2,
    M_X_BIAS,
    M_X_DRAG,
    M_X_GAIN,
    M_Y_BIAS,
    M_Y_DRAG,
    M_Y_GAIN,
)
from gcs.sim.runner import Scenario, flight_reference, scenario_plant

__all__ = ["BatchResult", "batch_refusal", "simulate_batch"]

FloatArray = npt.NDArray[np.float64]
State = tuple[float, float, float, float, float, float, float, float, float, float, float, float]
_PER_CELL = frozenset({"gains", "pid_gains", "options", "seed"})
"""The Scenario fields that may differ between the cells of one batch."""


def batch_refusal(scenario: Scenario) -> str | None:
    """Why ``scenario`` cannot fly in a batch (None when it can): a plugin controller runs
    Python each tick, and the full model's motor mixing is not written out here."""
    if not isinstance(scenario.controller, str):
        return f"controller {scenario.controller.name!r} is a plugin (Python), not a kernel"
    if scenario.controller not in CONTROLLER_KINDS:
        return f"controller {scenario.controller!r} is not a built-in law"
    if scenario.plant not in ("autopilot", "identified"):
        return f"plant {scenario.plant!r} is not batched (autopilot and identified are)"
    return None


@dataclasses.dataclass(frozen=True)
class BatchResult:
    """N flown cells of one scenario: what the metrics need, per cell.

    Attributes:
        scenarios: The cells, in order.
        t: Tick times, s (T,).
        reference: The shared reference (T, 12).
        position: True x, y, z per cell and tick, m (N, T, 3).
        tilt_command: Commanded φd, θd per cell and tick, rad (N, T, 2).
        thrust_command: Commanded collective thrust u1 per cell and tick, N (N, T): the
            command's column 3 of ``gcs sim``, which autotune's thrust limit reads.
        wall_seconds: Time of the compiled loop, s.
    """

    scenarios: tuple[Scenario, ...]
    t: FloatArray
    reference: FloatArray
    position: FloatArray
    tilt_command: FloatArray
    thrust_command: FloatArray
    wall_seconds: float

    @property
    def sim_seconds(self) -> float:
        """Simulated vehicle-seconds over all cells (``gcs sim``'s ``sim_seconds`` each)."""
        return len(self.scenarios) * self.t.size / self.scenarios[0].rate_hz

    def summary(self, i: int) -> dict[str, Any]:
        """Cell ``i``'s figures, each equal to :meth:`gcs.sim.runner.SimResult.summary`'s
        field of the same name."""
        w = metrics.eval_window(self.t.size, self.scenarios[i].eval_from)
        tr, rf, cm = self.position[i, w], self.reference[w], self.tilt_command[i, w]
        return {
            "rmse_mm": metrics.rmse_mm(tr, rf),
            "max_error_mm": metrics.max_error_mm(tr, rf),
            "max_tilt_cmd_deg": metrics.max_tilt_cmd_deg(cm),
            "chatter_deg_per_tick": metrics.chatter_deg_per_tick(cm),
            "sim_seconds": float(self.t.size / self.scenarios[i].rate_hz),
        }


def _shared(s: Scenario) -> dict[str, Any]:
    return {f.name: getattr(s, f.name) for f in dataclasses.fields(s) if f.name not in _PER_CELL}


def simulate_batch(scenarios: Sequence[Scenario], *, threads: int = 1) -> BatchResult:
    """Flies every scenario in one compiled call; they may differ only in gains, PID
    gains, options and seed.

    Args:
        scenarios: The cells.
        threads: Threads that fly the cells, each a contiguous share of them in its own
            compiled call (the kernel holds no GIL, and cells never interact, so the
            figures do not depend on the split). One by default: a caller beside a
            real-time loop (the UI) must not take every core.

    Raises:
        ValueError: The scenarios differ elsewhere, or one cannot be batched
            (:func:`batch_refusal`), or the duration or ``threads`` is out of range.
    """
    if not scenarios:
        raise ValueError("a batch needs at least one scenario")
    if not 1 <= threads <= 256:
        raise ValueError(f"threads must be in [1, 256], got {threads}")
    first = scenarios[0]
    reason = batch_refusal(first)
    if reason is not None:
        raise ValueError(f"cannot batch: {reason}")
    shared = _shared(first)
    for s in scenarios[1:]:
        other = _shared(s)
        for name, value in shared.items():
            if other[name] != value:
                raise ValueError(
                    f"a batch's scenarios may differ only in {', '.join(sorted(_PER_CELL))}; "
                    f"{name} differs"
                )
    dt = 1.0 / first.rate_hz
    t, refs, state0 = flight_reference(first)
    ticks = t.size
    n = len(scenarios)
    noise = np.empty((n, ticks, 6))
    dropped = np.empty((n, ticks), dtype=np.bool_)
    for i, s in enumerate(scenarios):
        noise[i], dropped[i] = s.mocap.draw(ticks, s.seed)
    gains = np.stack([s.gains.to_array() for s in scenarios])
    pid = np.stack([s.pid_gains.to_array() for s in scenarios])
    options = np.stack([s.options.to_array() for s in scenarios])
    model, vp, fp, wind, yaw_input, ground, substeps = scenario_plant(first).kernel_args()
    kind = CONTROLLER_KINDS[str(first.controller)]
    position = np.empty((n, ticks, 3))
    tilt = np.empty((n, ticks, 2))
    thrust = np.empty((n, ticks))
    args = (refs, noise, dropped, state0, model, vp, fp, wind, yaw_input, ground, substeps)
    law = (kind, gains, pid, options, first.vehicle.to_array(), dt)
    timing = (first.mocap.latency_ticks, lowpass_alpha(dt, first.mocap.cutoff_hz))
    # A zero-cell call loads the compiled loop, so the timing is of the flights alone.
    run_batch(*args, *law, *timing, position[:0], tilt[:0], thrust[:0])

    def fly(a: int, b: int) -> None:
        # Leading-axis slices stay C-contiguous: the same compiled signature.
        run_batch(
            refs, noise[a:b], dropped[a:b], *args[3:], kind, gains[a:b], pid[a:b],
            options[a:b], *law[4:], *timing, position[a:b], tilt[a:b], thrust[a:b],
        )  # fmt: skip

    bounds = np.linspace(0, n, min(threads, n) + 1).round().astype(int)
    start = time.perf_counter()
    if bounds.size == 2:
        fly(0, n)
    else:
        with concurrent.futures.ThreadPoolExecutor(max_workers=bounds.size - 1) as pool:
            shares = [pool.submit(fly, int(a), int(b)) for a, b in itertools.pairwise(bounds)]
            for share in shares:
                share.result()
    wall = time.perf_counter() - start
    return BatchResult(tuple(scenarios), t, refs, position, tilt, thrust, wall)


@inline_kernel
def _derivative(
    model: int,
    s: State,
    phi_d: float,
    theta_d: float,
    yaw_rate_d: float,
    u1: float,
    u4: float,
    vp: FloatArray,
    mp: FloatArray,
    wind: FloatArray,
    yaw_input: int,
    ground: bool,
) -> State:
    """:func:`gcs.core.models.derivative` for the autopilot and identified models, on
    scalars: the same operations in the same order, so the same bits."""
    m = vp[P_MASS]
    dx, dy, dz = thrust_direction(s[6], s[7], s[8])
    ax = (dx * u1 - vp[P_KFTX] * s[3] + wind[0]) / m
    ay = (dy * u1 - vp[P_KFTY] * s[4] + wind[1]) / m
    az = (dz * u1 - vp[P_KFTZ] * s[5] + wind[2]) / m - vp[P_G]
    if model == MODEL_IDENTIFIED:
        k = u1 / (m * vp[P_G])
        ax = mp[M_X_GAIN] * k * dx - mp[M_X_DRAG] * s[3] + mp[M_X_BIAS] + wind[0] / m
        ay = mp[M_Y_GAIN] * k * dy - mp[M_Y_DRAG] * s[4] + mp[M_Y_BIAS] + wind[1] / m
        p_dd = -mp[M_ROLL_2ZWN] * s[9] - mp[M_ROLL_WN2] * s[6] + mp[M_ROLL_KWN2] * phi_d
        t_dd = -mp[M_PITCH_2ZWN] * s[10] - mp[M_PITCH_WN2] * s[7] + mp[M_PITCH_KWN2] * theta_d
    else:
        p_dd, t_dd = autopilot_attitude_accel(s[6], s[9], phi_d, s[7], s[10], theta_d)
    psi_dot = s[11]
    if yaw_input == YAW_INPUT_TORQUE:
        torque = u4
    else:
        torque = vp[P_IZ] * AUTOPILOT_YAW_RATE_KP * (yaw_rate_d - psi_dot) + vp[P_KFAZ] * psi_dot
    y_dd = (torque - vp[P_KFAZ] * psi_dot) / vp[P_IZ]
    vx, vy, vz = s[3], s[4], s[5]
    if ground and s[2] <= 0.0 and az <= 0.0 and s[5] <= 0.0:
        vx = vy = vz = ax = ay = az = 0.0
    return (vx, vy, vz, ax, ay, az, s[9], s[10], s[11], p_dd, t_dd, y_dd)


@inline_kernel
def _step(s: State, a: float, d: State) -> State:
    """s + a·d, component by component (``state[i] + 0.5 * h * k1[i]`` of rk4_tick)."""
    return (
        s[0] + a * d[0],
        s[1] + a * d[1],
        s[2] + a * d[2],
        s[3] + a * d[3],
        s[4] + a * d[4],
        s[5] + a * d[5],
        s[6] + a * d[6],
        s[7] + a * d[7],
        s[8] + a * d[8],
        s[9] + a * d[9],
        s[10] + a * d[10],
        s[11] + a * d[11],
    )


@inline_kernel
def _combine(s: State, c: float, k1: State, k2: State, k3: State, k4: State) -> State:
    """s + h/6·(k1 + 2·k2 + 2·k3 + k4), component by component, in rk4_tick's order."""
    return (
        s[0] + c * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        s[1] + c * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        s[2] + c * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
        s[3] + c * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
        s[4] + c * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
        s[5] + c * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
        s[6] + c * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6]),
        s[7] + c * (k1[7] + 2.0 * k2[7] + 2.0 * k3[7] + k4[7]),
        s[8] + c * (k1[8] + 2.0 * k2[8] + 2.0 * k3[8] + k4[8]),
        s[9] + c * (k1[9] + 2.0 * k2[9] + 2.0 * k3[9] + k4[9]),
        s[10] + c * (k1[10] + 2.0 * k2[10] + 2.0 * k3[10] + k4[10]),
        s[11] + c * (k1[11] + 2.0 * k2[11] + 2.0 * k3[11] + k4[11]),
    )


@ieee_kernel
def _rk4_tick(
    model: int,
    state: FloatArray,
    cmd: FloatArray,
    vp: FloatArray,
    mp: FloatArray,
    wind: FloatArray,
    yaw_input: int,
    ground: bool,
    dt: float,
    substeps: int,
) -> None:
    """:func:`gcs.sim._integrator.rk4_tick` on scalars, ``state`` advanced in place."""
    s = (
        state[0],
        state[1],
        state[2],
        state[3],
        state[4],
        state[5],
        state[6],
        state[7],
        state[8],
        state[9],
        state[10],
        state[11],
    )
    phi_d, theta_d, rate_d, u1, u4 = cmd[0], cmd[1], cmd[2], cmd[3], cmd[4]
    h = dt / substeps
    for _ in range(substeps):
        k1 = _derivative(model, s, phi_d, theta_d, rate_d, u1, u4, vp, mp, wind, yaw_input, ground)
        tmp = _step(s, 0.5 * h, k1)
        k2 = _derivative(
            model, tmp, phi_d, theta_d, rate_d, u1, u4, vp, mp, wind, yaw_input, ground
        )
        tmp = _step(s, 0.5 * h, k2)
        k3 = _derivative(
            model, tmp, phi_d, theta_d, rate_d, u1, u4, vp, mp, wind, yaw_input, ground
        )
        tmp = _step(s, h, k3)
        k4 = _derivative(
            model, tmp, phi_d, theta_d, rate_d, u1, u4, vp, mp, wind, yaw_input, ground
        )
        s = _combine(s, h / 6.0, k1, k2, k3, k4)
        if ground and s[2] < 0.0:
            vz = 0.0 if s[5] < 0.0 else s[5]
            s = (s[0], s[1], 0.0, 0.0, 0.0, vz, s[6], s[7], s[8], s[9], s[10], s[11])
    for j in range(STATE_SIZE):
        state[j] = s[j]


@kernel
def run_batch(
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
    dt: float,
    latency: int,
    alpha: float,
    position: FloatArray,
    tilt: FloatArray,
    thrust: FloatArray,
) -> None:
    """Flies the first ``position.shape[0]`` cells over every tick of ``refs``.

    Cell i has its own ``gains[i]``, ``pid[i]``, ``options[i]`` and mocap ``noise[i]``,
    ``dropped[i]`` (ticks × 6, ticks); everything else is shared. Writes the true
    position (cells × ticks × 3), the commanded φd, θd (cells × ticks × 2) and the
    commanded u1 (cells × ticks) at every tick, as
    :func:`gcs.sim._closed_loop.run_closed_loop` writes its rows.
    """
    n = position.shape[0]
    ticks = refs.shape[0]
    depth = latency + 1
    state = np.empty((n, STATE_SIZE))
    memory = np.empty((n, ESTIMATOR_SIZE))
    est = np.zeros((n, STATE_SIZE))
    cmd = np.zeros((n, CMD_SIZE))
    diag = np.zeros((n, DIAG_SIZE))
    law_state = np.zeros((n, LAW_STATE_SIZE))
    history = np.empty((n, depth, 6))  # the last latency + 1 true poses, a ring
    pose = np.empty(6)
    applied = np.empty(CMD_SIZE)
    delay_roll = int(plant_fp[M_ROLL_DELAY]) if plant_model == MODEL_IDENTIFIED else 0
    delay_pitch = int(plant_fp[M_PITCH_DELAY]) if plant_model == MODEL_IDENTIFIED else 0
    for i in range(n):
        state[i, :] = state0
        estimator_init(state0, dt, memory[i])
    for k in range(ticks):
        ref = refs[k]
        for i in range(n):
            for j in range(3):
                position[i, k, j] = state[i, j]
            for j in range(6):
                history[i, k % depth, j] = state[i, POSE_COLUMNS[j]]
            past = k - latency
            if past >= 0:
                for j in range(6):
                    pose[j] = history[i, past % depth, j]
            else:
                for j in range(6):
                    c = POSE_COLUMNS[j]
                    pose[j] = state0[c] + state0[c + 3] * past * dt
            for j in range(6):
                pose[j] += noise[i, k, j]
            pose[5] = wrap_angle(pose[5])
            estimator_update(pose, not dropped[i, k], alpha, dt, memory[i], est[i])
            # gcs sim's loop writes each tick's command into a fresh row of zeros.
            cmd[i, :] = 0.0
            diag[i, :] = 0.0
            controller_step(
                ctrl_kind,
                est[i],
                ref,
                gains[i],
                pid[i],
                options[i],
                ctrl_vp,
                law_state[i],
                dt,
                cmd[i],
                diag[i],
            )
            tilt[i, k, 0] = cmd[i, 0]
            tilt[i, k, 1] = cmd[i, 1]
            thrust[i, k] = cmd[i, 3]
            for j in range(CMD_SIZE):
                applied[j] = cmd[i, j]
            if plant_model == MODEL_IDENTIFIED:
                applied[0] = tilt[i, k - delay_roll, 0] if k - delay_roll >= 0 else 0.0
                applied[1] = tilt[i, k - delay_pitch, 1] if k - delay_pitch >= 0 else 0.0
            _rk4_tick(
                plant_model,
                state[i],
                applied,
                plant_vp,
                plant_fp,
                wind,
                yaw_input,
                ground,
                dt,
                substeps,
            )

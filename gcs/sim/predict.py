"""Predict before apply: the next seconds of a flight, flown ahead in the simulator.

A prediction starts from a state (the live estimate, or a recorded one) at a time into
the reference, and flies the same closed loop as ``gcs sim`` (mocap noise → estimator →
controller → plant) for a horizon, once per gain set. So an operator sees what the staged
gains will do next to what the flying ones do, on the same model and the same noise,
before anything reaches the vehicle.

Given the true state and the estimator's memory of a run at a tick, and that run's seed
and tick, a prediction continues that run exactly (``tests/sim/test_predict.py``): the
prediction's own error is only what it cannot know (the state it starts from, the noise
to come, and the model).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np
import numpy.typing as npt

from gcs.core import metrics
from gcs.core.controller import KernelController
from gcs.core.estimator import ESTIMATOR_SIZE, estimator_init, lowpass_alpha
from gcs.core.layout import CMD_SIZE, DIAG_SIZE, REF_SIZE, STATE_SIZE
from gcs.core.smc import SlidingModeGains
from gcs.core.trajectories import Trajectory
from gcs.sim._closed_loop import run_closed_loop
from gcs.sim.runner import Scenario, scenario_plant

__all__ = [
    "FIT_ROWS",
    "HORIZON_MAX_S",
    "PredictStart",
    "Predicted",
    "predict",
    "predict_one",
    "reference_time",
    "start_from_poses",
]

FloatArray = npt.NDArray[np.float64]
HORIZON_MAX_S = 120.0
"""Longest horizon, s: two minutes is many laps of any lab trajectory, and keeps a
prediction well under the 200 ms an operator waits for it."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class PredictStart:
    """Where a prediction starts.

    Attributes:
        t: Time into the reference, s.
        state: Vehicle state (:data:`gcs.core.layout.STATE_SIZE`: position m, velocity
            m/s, roll, pitch, yaw rad and their rates rad/s).
        memory: The estimator's memory at that tick (None: warm-started from ``state``,
            as a fresh estimator would be).
        noise_tick: Ticks of the seed's noise stream already used (0: a fresh stream),
            so a prediction can continue a run with the noise that run would have drawn.
        repeat: The reference starts again at its end (a trajectory flown with repeat).
    """

    t: float
    state: FloatArray
    memory: FloatArray | None = None
    noise_tick: int = 0
    repeat: bool = False

    def __post_init__(self) -> None:
        if not math.isfinite(self.t) or self.t < 0.0:
            raise ValueError(f"predict: start t must be a finite time >= 0 s, got {self.t!r}")
        state = np.asarray(self.state, dtype=np.float64)
        if state.shape != (STATE_SIZE,) or not np.all(np.isfinite(state)):
            raise ValueError(
                f"predict: start state must be {STATE_SIZE} finite values, got shape {state.shape}"
            )
        if self.memory is not None and np.asarray(self.memory).shape != (ESTIMATOR_SIZE,):
            raise ValueError(f"predict: estimator memory must be {ESTIMATOR_SIZE} values")
        if self.noise_tick < 0:
            raise ValueError(f"predict: noise_tick must be >= 0, got {self.noise_tick}")


FIT_ROWS = 24
"""Rows (0.2 s at 120 Hz) of the quadratic fit that gives a start's rates."""


def start_from_poses(
    t: FloatArray, pose: FloatArray, *, t_ref: float, repeat: bool = False, fit_rows: int = FIT_ROWS
) -> PredictStart:
    """A start from what telemetry carries: the last estimated poses, oldest first.

    The velocity and the angular rates are the slope, at the last row, of a quadratic
    least-squares fit to the last ``fit_rows`` poses. The estimator's own velocity is a
    low-pass-filtered difference, which lags the vehicle's: started from it,
    `gcs bench predict` missed the flown RMSE by up to 25 %; from the fit, by under 8 %.

    Args:
        t: Times of the rows, s (increasing).
        pose: Rows of x, y, z (m) and φ, θ, ψ (rad).
        t_ref: Time into the reference of the last row, s.
        repeat: The reference repeats (see :class:`PredictStart`).
        fit_rows: Rows fitted (3 or more; fewer rows give zero rates).
    """
    t = np.asarray(t, dtype=np.float64)
    pose = np.asarray(pose, dtype=np.float64)
    if pose.ndim != 2 or pose.shape[1] != 6 or pose.shape[0] != t.shape[0] or t.size == 0:
        raise ValueError(f"predict: poses must be N x 6 with N times, got {pose.shape}")
    state = np.zeros(STATE_SIZE)
    state[0:3] = pose[-1, 0:3]
    state[6:9] = pose[-1, 3:6]
    n = min(fit_rows, t.size)
    if n >= 3:
        tau = t[-n:] - t[-1]
        angles = pose[-n:].copy()
        angles[:, 5] = np.unwrap(angles[:, 5])
        basis = np.vstack([np.ones(n), tau, tau * tau]).T
        coef, *_ = np.linalg.lstsq(basis, angles, rcond=None)
        if np.all(np.isfinite(coef[1])):
            state[3:6] = coef[1, 0:3]
            state[9:12] = coef[1, 3:6]
    return PredictStart(t=t_ref, state=state, repeat=repeat)


@dataclasses.dataclass(frozen=True)
class Predicted:
    """One gain set's predicted flight: every tick's arrays and its figures.

    Attributes:
        t: Time into the reference of each tick, s.
        truth: The simulated vehicle's state each tick (ticks × 12).
        estimate: The estimator's output each tick.
        reference: The reference each tick (ticks × 12).
        command: The controller's command each tick.
        final_state: The state one tick after the last row.
        final_memory: The estimator's memory after the last row.
    """

    t: FloatArray
    truth: FloatArray
    estimate: FloatArray
    reference: FloatArray
    command: FloatArray
    final_state: FloatArray
    final_memory: FloatArray

    def figures(self) -> dict[str, float]:
        """RMSE per axis (mm), the largest 3D error (mm), the largest commanded tilt (°)
        and the chatter (mean |Δθd| a tick, °), over the whole horizon."""
        rmse = metrics.rmse_mm(self.truth, self.reference)
        return {
            "rmse_x_mm": rmse["x"],
            "rmse_y_mm": rmse["y"],
            "rmse_z_mm": rmse["z"],
            "max_error_mm": metrics.max_error_mm(self.truth, self.reference),
            "max_tilt_deg": metrics.max_tilt_cmd_deg(self.command),
            "chatter_deg_per_tick": metrics.chatter_deg_per_tick(self.command),
        }


def _reference(trajectory: Trajectory, start: PredictStart, times: FloatArray) -> FloatArray:
    tau = start.t + times
    if start.repeat:
        tau = np.mod(tau, trajectory.duration)
    refs = np.ascontiguousarray(trajectory.sample(tau), dtype=np.float64)
    if refs.shape != (times.size, REF_SIZE) or not np.all(np.isfinite(refs)):
        raise ValueError(
            f"predict: the trajectory's sample(t) must return finite values of shape "
            f"(N, {REF_SIZE}), got shape {refs.shape}"
        )
    return refs


def predict_one(
    scenario: Scenario,
    *,
    start: PredictStart,
    horizon_s: float,
    gains: SlidingModeGains | None = None,
    ramp_from: SlidingModeGains | None = None,
    ramp_s: float = 0.0,
) -> Predicted:
    """Flies ``scenario``'s closed loop from ``start`` for ``horizon_s``.

    Args:
        scenario: The trajectory, controller, plant, model, limits, mocap noise, seed and
            rate (its duration is not used).
        start: Where and when the flight starts.
        horizon_s: How long to fly, s, in (0, :data:`HORIZON_MAX_S`].
        gains: The sliding-mode gains (None: the scenario's).
        ramp_from: The gains flying before ``gains`` were applied at the start: the
            controller blends them linearly into ``gains`` over ``ramp_s`` (its
            ``--gain-ramp``), and so does the prediction. None: ``gains`` from the start.
        ramp_s: The ramp's length, s.

    Raises:
        ValueError: A horizon out of range, a bad start, or a bad reference.
    """
    if not (math.isfinite(horizon_s) and 0.0 < horizon_s <= HORIZON_MAX_S):
        raise ValueError(f"predict: horizon must be in (0, {HORIZON_MAX_S:g}] s, got {horizon_s!r}")
    if not isinstance(scenario.controller, str):
        raise ValueError("predict: only built-in controllers can be flown ahead")
    dt = 1.0 / scenario.rate_hz
    ticks = round(horizon_s * scenario.rate_hz) + 1
    times = np.arange(ticks, dtype=np.float64) * dt
    refs = _reference(scenario.trajectory, start, times)
    streams = scenario.mocap.streams(scenario.seed)
    if start.noise_tick:
        streams.draw(start.noise_tick)  # the ticks the run before the start used
    noise, dropped = streams.draw(ticks)
    controller = KernelController(
        scenario.controller,
        gains=scenario.gains if gains is None else gains,
        pid_gains=scenario.pid_gains,
        options=scenario.options,
        vehicle=scenario.vehicle,
        rate_hz=scenario.rate_hz,
    )
    kind, gain_arr, pid, options, ctrl_vp, integral, _ = controller.kernel_args()
    ramp_ticks = 0
    if ramp_from is not None and ramp_s > 0.0:
        target = gain_arr.copy()
        source = KernelController(
            scenario.controller, gains=ramp_from, pid_gains=scenario.pid_gains,
            options=scenario.options, vehicle=scenario.vehicle, rate_hz=scenario.rate_hz,
        ).kernel_args()[1].copy()  # fmt: skip
        ramp_ticks = min(ticks, math.ceil(ramp_s / dt))
    model, vp, fp, wind, yaw_input, ground, substeps = scenario_plant(scenario).kernel_args()
    state0 = np.ascontiguousarray(start.state, dtype=np.float64).copy()
    state = state0.copy()
    memory = np.empty(ESTIMATOR_SIZE)
    if start.memory is None:
        estimator_init(state0, dt, memory)
    else:
        memory[:] = start.memory
    truth = np.zeros((ticks, STATE_SIZE))
    est = np.zeros((ticks, STATE_SIZE))
    cmd = np.zeros((ticks, CMD_SIZE))
    diag = np.zeros((ticks, DIAG_SIZE))
    alpha = lowpass_alpha(dt, scenario.mocap.cutoff_hz)

    def fly(k0: int, k1: int) -> None:
        run_closed_loop(
            refs, noise, dropped, state0, model, vp, fp, wind, yaw_input, ground,
            substeps, kind, gain_arr, pid, options, ctrl_vp, integral, dt,
            scenario.mocap.latency_ticks, alpha, k0, k1, state, memory, truth, est, cmd, diag,
        )  # fmt: skip

    for k in range(ramp_ticks):  # the controller's GainRamp: one blend a tick
        w = min(k * dt / ramp_s, 1.0)
        gain_arr[:] = source + w * (target - source)
        fly(k, k + 1)
    if ramp_ticks:
        gain_arr[:] = target
    fly(ramp_ticks, ticks)
    return Predicted(start.t + times, truth, est, refs, cmd, state, memory)


def predict(
    scenario: Scenario,
    *,
    start: PredictStart,
    horizon_s: float,
    gains: Mapping[str, SlidingModeGains],
    ramp_from: SlidingModeGains | None = None,
    ramp_s: float = 0.0,
) -> dict[str, Predicted]:
    """:func:`predict_one` for each named gain set (e.g. ``flying`` and ``staged``), on
    the same start, model and noise, so that their difference is the gains'."""
    return {
        name: predict_one(
            scenario,
            start=start,
            horizon_s=horizon_s,
            gains=g,
            ramp_from=ramp_from,
            ramp_s=ramp_s,
        )
        for name, g in gains.items()
    }


def reference_time(
    trajectory: Trajectory, position: FloatArray, *, guess: float, window_s: float = 1.0
) -> float:
    """The time into ``trajectory`` whose reference position is ``position`` (a telemetry
    row's x_d, y_d, z_d), searched within ``window_s`` of ``guess`` (s); ``guess`` itself
    where nothing there is within 5 cm.

    The UI's guess (the status's progress, sent at 2 Hz) can be a few ticks off; a
    prediction started at the wrong time into the reference starts with an error the
    vehicle does not have."""
    target = np.asarray(position, dtype=np.float64)[None, :]
    lo, hi = max(0.0, guess - window_s), guess + window_s
    best, dist = guess, math.inf
    for _ in range(3):  # 1 ms, then 10 µs, then 0.1 µs apart
        taus = np.linspace(lo, hi, 201 if dist < math.inf else 2001)
        d = np.linalg.norm(trajectory.sample(taus)[:, 0:3] - target, axis=1)
        i = int(np.argmin(d))
        best, dist = float(taus[i]), float(d[i])
        step = taus[1] - taus[0]
        lo, hi = max(0.0, best - step), best + step
    return best if dist <= 0.05 else guess

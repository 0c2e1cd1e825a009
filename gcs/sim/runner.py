"""Runs one scenario: a trajectory flown by a controller on a simulated plant."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from gcs.core import metrics
from gcs.core.controller import Controller, ControllerName, KernelController
from gcs.core.estimator import (
    ESTIMATOR_SIZE,
    MocapNoise,
    estimator_init,
    estimator_update,
    lowpass_alpha,
)
from gcs.core.layout import CMD_SIZE, DIAG_SIZE, REF_SIZE, STATE_SIZE
from gcs.core.params import FullModelParams, VehicleParams
from gcs.core.pid import PidGains
from gcs.core.smc import SlidingModeGains, SmcOptions
from gcs.core.trajectories import Trajectory
from gcs.core.vehicle_model import VehicleModel
from gcs.sim._closed_loop import run_closed_loop
from gcs.sim.mocap import SimMocap
from gcs.sim.plant import PlantModel, SimPlant

__all__ = ["Scenario", "SimResult", "flight_reference", "scenario_plant", "simulate"]

FloatArray = npt.NDArray[np.float64]
Engine = Literal["compiled", "python"]
MAX_TICKS = 120 * 3600 * 4  # four hours at 120 Hz; beyond this the arrays get silly


@dataclasses.dataclass(frozen=True, kw_only=True)
class Scenario:
    """Everything that decides a simulated flight. Same scenario + seed → same numbers.

    Attributes:
        name: Label for reports (e.g. ``circle``).
        trajectory: The reference; the vehicle starts at its ``initial_state()``.
        duration: Flight time, s (default: the trajectory's).
        controller: A built-in name, or any :class:`Controller` (runs the Python loop).
        gains: Sliding-mode gains.
        pid_gains: PID gains.
        options: Drag readings and limits of the controller.
        plant: Model flown: ``autopilot``, ``identified`` or ``full``.
        vehicle: Parameters of the simulated vehicle (and of the controller's model).
        full: Rotor constants of the full model.
        model: Coefficients of the identified plant (``gcs identify``'s file), or None
            for the paper's eqs 12 and 13.
        mocap: Noise, latency and dropouts of the motion capture.
        wind: Constant world-frame force, N.
        seed: Seed of the noise generator.
        rate_hz: Controller (and mocap) rate, Hz.
        substeps: RK4 sub-steps per tick.
        eval_from: Start of the metrics window as a fraction of the run.
    """

    name: str
    trajectory: Trajectory
    duration: float | None = None
    controller: ControllerName | Controller = "smc"
    gains: SlidingModeGains = dataclasses.field(default_factory=SlidingModeGains)
    pid_gains: PidGains = dataclasses.field(default_factory=PidGains)
    options: SmcOptions = dataclasses.field(default_factory=SmcOptions)
    plant: PlantModel = "autopilot"
    vehicle: VehicleParams = dataclasses.field(default_factory=VehicleParams)
    full: FullModelParams = dataclasses.field(default_factory=FullModelParams)
    model: VehicleModel | None = None
    mocap: MocapNoise = dataclasses.field(default_factory=MocapNoise)
    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    seed: int = 0
    rate_hz: float = 120.0
    substeps: int = 10
    eval_from: float = 0.2

    @property
    def flight_time(self) -> float:
        """The run's length, s."""
        return self.trajectory.duration if self.duration is None else self.duration

    def settings(self) -> dict[str, Any]:
        """The settings a report should carry, JSON-ready."""
        ctrl = self.controller if isinstance(self.controller, str) else self.controller.name
        return {
            "controller": ctrl,
            "plant": self.plant,
            **({} if self.model is None else {"model": self.model.as_dict()}),
            "duration_s": self.flight_time,
            "rate_hz": self.rate_hz,
            "substeps": self.substeps,
            "gains": self.gains.as_dict(),
            "pid_gains": self.pid_gains.as_dict(),
            "options": dataclasses.asdict(self.options),
            "mocap": dataclasses.asdict(self.mocap),
            "wind_n": list(self.wind),
            "seed": self.seed,
            "eval_from": self.eval_from,
        }


@dataclasses.dataclass(frozen=True)
class SimResult:
    """A flown scenario: every tick's arrays and the metrics over the evaluation window."""

    scenario: Scenario
    t: FloatArray
    truth: FloatArray
    estimate: FloatArray
    reference: FloatArray
    command: FloatArray
    diagnostics: FloatArray
    wall_seconds: float

    @property
    def window(self) -> slice:
        """Rows of the metrics window."""
        return metrics.eval_window(self.t.size, self.scenario.eval_from)

    def summary(self) -> dict[str, Any]:
        """The metrics a control engineer reads first (units in the key names)."""
        w = self.window
        tr, rf, cm = self.truth[w], self.reference[w], self.command[w]
        out: dict[str, Any] = {
            "scenario": self.scenario.name,
            "rmse_mm": metrics.rmse_mm(tr, rf),
            "yaw_rmse_deg": metrics.yaw_rmse_deg(tr, rf),
            "max_error_mm": metrics.max_error_mm(tr, rf),
            "max_tilt_cmd_deg": metrics.max_tilt_cmd_deg(cm),
            "chatter_deg_per_tick": metrics.chatter_deg_per_tick(cm),
            "guarded_ticks": int(np.sum(self.diagnostics[:, 16] > 0.5)),
            "sim_seconds": float(self.t.size / self.scenario.rate_hz),
            "wall_seconds": self.wall_seconds,
        }
        return out

    def step_response(self) -> dict[str, dict[str, float | None]]:
        """Rise (90 % → 10 % of the initial error) and 2 % settling times, s, per axis."""
        rise: dict[str, float | None] = {}
        settle: dict[str, float | None] = {}
        for i, axis in enumerate("xy"):
            err = self.truth[:, i] - self.reference[:, i]
            rise[axis] = metrics.rise_time(self.t, err)
            settle[axis] = metrics.settle_time(self.t, err)
        return {"rise_time_s": rise, "settle_time_s": settle}


def _kernel_controller(s: Scenario) -> Controller:
    if not isinstance(s.controller, str):
        return s.controller
    return KernelController(
        s.controller,
        gains=s.gains,
        pid_gains=s.pid_gains,
        options=s.options,
        vehicle=s.vehicle,
        rate_hz=s.rate_hz,
    )


def flight_reference(scenario: Scenario) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The run's tick times (s), its reference at every tick (ticks × 12) and the initial
    state, checked.

    Raises:
        ValueError: The duration gives too few or too many ticks, or the trajectory
            returns a bad shape, non-finite values, or a reference below the ground.
    """
    dt = 1.0 / scenario.rate_hz
    ticks = round(scenario.flight_time * scenario.rate_hz) + 1
    if not 2 <= ticks <= MAX_TICKS:
        raise ValueError(
            f"duration must give 2 to {MAX_TICKS} ticks at {scenario.rate_hz:g} Hz, "
            f"got {scenario.flight_time!r} s"
        )
    t = np.arange(ticks, dtype=np.float64) * dt
    refs = np.ascontiguousarray(scenario.trajectory.sample(t), dtype=np.float64)
    if refs.shape != (ticks, REF_SIZE) or not np.all(np.isfinite(refs)):
        raise ValueError(
            f"trajectory {scenario.name}: sample(t) must return finite values of shape "
            f"(N, {REF_SIZE}), got shape {refs.shape}"
        )
    lowest = int(np.argmin(refs[:, 2]))
    if refs[lowest, 2] < 0.0:
        raise ValueError(
            f"trajectory {scenario.name}: z must stay >= 0 m (the ground), reaches "
            f"{refs[lowest, 2]:.2f} m at t = {t[lowest]:.2f} s"
        )
    state0 = np.ascontiguousarray(scenario.trajectory.initial_state(), dtype=np.float64)
    return t, refs, state0


def scenario_plant(scenario: Scenario) -> SimPlant:
    """The simulated vehicle ``scenario`` flies."""
    return SimPlant(
        scenario.plant,
        vehicle=scenario.vehicle,
        full=scenario.full,
        vehicle_model=scenario.model,
        wind=scenario.wind,
        substeps=scenario.substeps,
    )


def simulate(
    scenario: Scenario,
    *,
    engine: Engine | None = None,
    progress: Callable[[float], None] | None = None,
) -> SimResult:
    """Flies ``scenario``.

    Args:
        scenario: What to fly.
        engine: ``compiled`` runs the whole loop as machine code (built-in controllers
            only); ``python`` steps the same kernels from Python, tick by tick, and
            accepts any :class:`Controller`. Default: compiled when possible.
        progress: Called with the fraction flown, in [0, 1], every simulated minute.
    """
    dt = 1.0 / scenario.rate_hz
    t, refs, state0 = flight_reference(scenario)
    ticks = t.size
    noise, dropped = scenario.mocap.draw(ticks, scenario.seed)
    alpha = lowpass_alpha(dt, scenario.mocap.cutoff_hz)
    controller = _kernel_controller(scenario)
    plant = scenario_plant(scenario)
    truth = np.zeros((ticks, STATE_SIZE))
    est = np.zeros((ticks, STATE_SIZE))
    cmd = np.zeros((ticks, CMD_SIZE))
    diag = np.zeros((ticks, DIAG_SIZE))
    if engine is None:
        engine = "compiled" if isinstance(controller, KernelController) else "python"
    start = time.perf_counter()
    if engine == "compiled":
        if not isinstance(controller, KernelController):
            raise ValueError("engine compiled needs a built-in controller (smc, smc-pid, pid)")
        kind, gains, pid, options, ctrl_vp, integral, _ = controller.kernel_args()
        model, vp, fp, wind, yaw_input, ground, substeps = plant.kernel_args()
        state = state0.copy()
        memory = np.empty(ESTIMATOR_SIZE)
        estimator_init(state0, dt, memory)
        inputs = (refs, noise, dropped, state0, model, vp, fp, wind, yaw_input, ground)
        law = (substeps, kind, gains, pid, options, ctrl_vp, integral, dt)
        timing = (scenario.mocap.latency_ticks, alpha)
        outputs = (state, memory, truth, est, cmd, diag)
        # A zero-tick call loads the compiled loop, so the timing is of the flight alone.
        run_closed_loop(*inputs, *law, *timing, 0, 0, *outputs)
        start = time.perf_counter()
        chunk = int(60 * scenario.rate_hz)
        for k0 in range(0, ticks, chunk):
            k1 = min(k0 + chunk, ticks)
            run_closed_loop(*inputs, *law, *timing, k0, k1, *outputs)
            if progress is not None:
                progress(k1 / ticks)
    else:
        mocap = SimMocap(scenario.mocap, seed=scenario.seed, state0=state0, dt=dt)
        _python_loop(controller, plant, refs, mocap, state0, dt, alpha, truth, est, cmd, diag)
    wall = time.perf_counter() - start
    return SimResult(scenario, t, truth, est, refs, cmd, diag, wall)


def _python_loop(
    controller: Controller,
    plant: SimPlant,
    refs: FloatArray,
    mocap: SimMocap,
    state0: FloatArray,
    dt: float,
    alpha: float,
    truth: FloatArray,
    est: FloatArray,
    cmd: FloatArray,
    diag: FloatArray,
) -> None:
    """The loop of ``run_closed_loop``, stepped from Python (for any controller)."""
    controller.reset()
    plant.reset(state0)
    memory = np.empty(ESTIMATOR_SIZE)
    estimator_init(state0, dt, memory)
    for k in range(refs.shape[0]):
        truth[k] = plant.state
        pose, valid = mocap.sample(truth[k])
        estimator_update(pose, valid, alpha, dt, memory, est[k])
        c, d = controller.step(est[k], refs[k])
        cmd[k] = c
        diag[k] = d
        plant.step(cmd[k], dt)

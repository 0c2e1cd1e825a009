"""Flying plugins in the headless simulator, and ``--set`` for their parameters."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from gcs.core.estimator import lowpass_alpha
from gcs.core.layout import CMD_SIZE, DIAG_SIZE, STATE_SIZE
from gcs.plugins._guard import GuardedController, GuardedPlantOption, GuardedTrajectory
from gcs.plugins._params import parse_value
from gcs.plugins._registry import Plugin
from gcs.sim.mocap import SimMocap
from gcs.sim.plant import SimPlant
from gcs.sim.runner import Scenario, SimResult, simulate

__all__ = ["PluginChoice", "faults_of", "simulate_with_plugins", "split_assignments"]

FloatArray = npt.NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class PluginChoice:
    """A plugin chosen for a run, with the parameter values given to it."""

    plugin: Plugin
    values: dict[str, Any] = dataclasses.field(default_factory=dict)


def split_assignments(
    pairs: Iterable[str], plugins: Sequence[Plugin], *, core_names: Iterable[str] = ()
) -> tuple[list[str], dict[str, dict[str, Any]]]:
    """Sorts ``--set NAME=VALUE`` pairs into the core's and each chosen plugin's.

    ``PLUGIN.NAME=VALUE`` always goes to that plugin; a bare ``NAME`` goes to the one chosen
    plugin that declares it, unless it is a core setting (a gain), which wins.

    Returns:
        (the pairs left for the core, {plugin name: {parameter: typed value}}).

    Raises:
        ValueError: A ``PLUGIN.NAME`` whose plugin is not chosen or has no such parameter,
            or a bare name two chosen plugins declare.
    """
    core = set(core_names)
    by_name = {p.name: p for p in plugins}
    rest: list[str] = []
    out: dict[str, dict[str, Any]] = {p.name: {} for p in plugins}
    for pair in pairs:
        name, sep, text = pair.partition("=")
        name = name.strip()
        owner, dot, pname = name.partition(".")
        if sep and dot:
            plugin = by_name.get(owner)
            if plugin is None:
                chosen = ", ".join(by_name) or "none"
                raise ValueError(f"--set {name}: no chosen plugin {owner!r}; chosen: {chosen}")
            param = plugin.param(pname)
            if param is None:
                allowed = ", ".join(p.name for p in plugin.params) or "none"
                raise ValueError(
                    f"--set {name}: {owner} has no parameter {pname!r}; allowed: {allowed}"
                )
            out[owner][pname] = parse_value(param, text)
            continue
        owners = [p for p in plugins if p.param(name) is not None]
        if not sep or name in core or not owners:
            rest.append(pair)
            continue
        if len(owners) > 1:
            raise ValueError(
                f"--set {name}: {', '.join(p.name for p in owners)} all declare it; "
                f"write PLUGIN.{name}=VALUE"
            )
        param = owners[0].param(name)
        assert param is not None
        out[owners[0].name][name] = parse_value(param, text)
    return rest, out


def faults_of(*guarded: Any) -> list[str]:
    """The fault messages of the guarded plugins that were stopped."""
    return [g.fault for g in guarded if g is not None and getattr(g, "fault", None)]


class _ForcedPlant(SimPlant):
    """The sim plant with plant plugins' forces added to its constant wind each tick."""

    def __init__(self, options: Sequence[GuardedPlantOption], **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.options = list(options)
        self._base = self.wind.copy()
        self.t = 0.0

    def reset(self, state: FloatArray | None = None) -> None:
        super().reset(state)
        self.t = 0.0
        for option in self.options:
            option.reset()

    def step(self, command: FloatArray, dt: float) -> FloatArray:
        force = self._base.copy()
        for option in self.options:
            force += option.force(self.t, self.state, command)
        self.wind[:] = force  # held over the tick, as the controller's command is
        self.t += dt
        return super().step(command, dt)


def simulate_with_plugins(
    scenario: Scenario, *, plant_options: Sequence[GuardedPlantOption] = ()
) -> SimResult:
    """Flies ``scenario`` (whose trajectory or controller may be a guarded plugin) with the
    plant plugins' forces; without any, this is :func:`gcs.sim.runner.simulate`.

    The loop is the runner's Python loop (mocap → estimator → controller → plant), with the
    same noise streams, so a plugin run and a built-in run of one seed are comparable.
    """
    if not plant_options:
        return simulate(scenario)
    dt = 1.0 / scenario.rate_hz
    ticks = round(scenario.flight_time * scenario.rate_hz) + 1
    t = np.arange(ticks, dtype=np.float64) * dt
    refs = np.ascontiguousarray(scenario.trajectory.sample(t), dtype=np.float64)
    state0 = np.ascontiguousarray(scenario.trajectory.initial_state(), dtype=np.float64)
    from gcs.sim.runner import _kernel_controller, _python_loop

    controller = _kernel_controller(scenario)
    plant = _ForcedPlant(
        plant_options,
        model=scenario.plant,
        vehicle=scenario.vehicle,
        full=scenario.full,
        wind=scenario.wind,
        substeps=scenario.substeps,
    )
    mocap = SimMocap(scenario.mocap, seed=scenario.seed, state0=state0, dt=dt)
    alpha = lowpass_alpha(dt, scenario.mocap.cutoff_hz)
    truth = np.zeros((ticks, STATE_SIZE))
    est = np.zeros((ticks, STATE_SIZE))
    cmd = np.zeros((ticks, CMD_SIZE))
    diag = np.zeros((ticks, DIAG_SIZE))
    start = time.perf_counter()
    _python_loop(controller, plant, refs, mocap, state0, dt, alpha, truth, est, cmd, diag)
    return SimResult(scenario, t, truth, est, refs, cmd, diag, time.perf_counter() - start)


def is_guarded(obj: Any) -> bool:
    """Whether ``obj`` is one of the plugin guards."""
    return isinstance(obj, GuardedController | GuardedTrajectory | GuardedPlantOption)

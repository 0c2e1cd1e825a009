"""A ``gcs sim`` scenario flown by the controller process (``gcs controller --scenario``).

With ``--clock sim`` the ticks run back to back and the numbers equal ``gcs sim``'s for the
same scenario and seed: the same kernels, the same noise streams, the same start state.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from gcs.controller.node import ControllerNode
from gcs.core.layout import CMD_SIZE, DIAG_SIZE, REF_SIZE, STATE_SIZE
from gcs.core.trajectories import Trajectory
from gcs.sim.runner import Scenario, SimResult

__all__ = ["fly_scenario"]


class _Recorder:
    def __init__(self, ticks: int) -> None:
        self.truth = np.zeros((ticks, STATE_SIZE))
        self.est = np.zeros((ticks, STATE_SIZE))
        self.ref = np.zeros((ticks, REF_SIZE))
        self.cmd = np.zeros((ticks, CMD_SIZE))
        self.diag = np.zeros((ticks, DIAG_SIZE))
        self.n = 0

    def __call__(self, node: ControllerNode) -> None:
        i = self.n
        if i >= self.truth.shape[0]:
            return
        self.truth[i] = node.plant.state
        self.est[i] = node.estimate
        self.ref[i] = node.reference
        self.cmd[i] = node.command
        self.diag[i] = node.diag
        self.n += 1


def fly_scenario(
    node: ControllerNode,
    name: str,
    trajectory: Trajectory,
    *,
    duration: float | None = None,
    eval_from: float = 0.2,
    stop: threading.Event | None = None,
) -> SimResult:
    """Flies ``trajectory`` from its initial state for its whole duration; returns the
    run as :func:`gcs.sim.runner.simulate` would."""
    c = node.config
    flight_time = trajectory.duration if duration is None else duration
    ticks = round(flight_time * c.rate_hz) + 1
    recorder = _Recorder(ticks)
    node.on_tick.append(recorder)
    node.place(trajectory.initial_state())
    node.flight.begin_scenario(0.0, trajectory)
    start = time.perf_counter()
    node.run(ticks=ticks, stop=stop)
    wall = time.perf_counter() - start
    node.on_tick.remove(recorder)
    scenario = Scenario(
        name=name,
        duration=duration,
        trajectory=trajectory,
        controller=c.controller if node.law is node.controller else node.law,
        gains=node.settings.gains,
        pid_gains=node.settings.pid_gains,
        options=node.settings.options,
        plant=c.plant_model,
        mocap=c.mocap,
        wind=c.wind,
        seed=c.seed,
        rate_hz=c.rate_hz,
        eval_from=eval_from,
    )
    n = recorder.n
    t = np.arange(n, dtype=np.float64) / c.rate_hz
    return SimResult(
        scenario,
        t,
        recorder.truth[:n],
        recorder.est[:n],
        recorder.ref[:n],
        recorder.cmd[:n],
        recorder.diag[:n],
        wall,
    )

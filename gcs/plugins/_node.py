"""Plugins in the controller process: a guarded controller, plugin trajectories, plant forces.

Everything here runs on the loop thread, in a tick observer that the node calls after the
controller's step and before the plant's: a stopped plugin is reported once and the vehicle
is put in HOVER (hold) under the built-in controller.
"""

from __future__ import annotations

import logging
import weakref
from typing import Any

import numpy as np

from gcs.plugins._guard import GuardedController, GuardedPlantOption, GuardedTrajectory

__all__ = ["PluginWatch"]

_log = logging.getLogger(__name__)


class PluginWatch:
    """Watches a node's plugins each tick (``node.on_tick``) and applies plant forces.

    Args:
        law: The guarded controller plugin the node flies, if any.
        plant_options: Guarded plant plugins whose forces push the sim vehicle.
    """

    def __init__(
        self,
        *,
        law: GuardedController | None = None,
        plant_options: list[GuardedPlantOption] | None = None,
    ) -> None:
        self.law = law
        self.plant_options = plant_options or []
        self.trajectories: list[GuardedTrajectory] = []
        # The guards whose fault was reported, held weakly: an id() is reused once its
        # object is freed, and the same fault text can come from a new instance.
        self.reported: weakref.WeakSet[Any] = weakref.WeakSet()
        self._base: Any = None
        self._forcing = False

    def make_trajectory(self, registry: Any) -> Any:
        """The node's ``make_trajectory`` hook: the registry's, remembering plugin ones."""

        def build(name: str, **params: object) -> Any:
            traj = registry.make_trajectory(name, **params)
            if isinstance(traj, GuardedTrajectory):
                # Sampled whole here (20 Hz, as the flight's own check), so a plugin that
                # fails somewhere along its length is refused at upload, not mid-flight.
                traj.sample(np.linspace(0.0, traj.duration, int(traj.duration * 20.0) + 2))
                if traj.fault is not None:
                    raise ValueError(traj.fault)
                self.trajectories = [t for t in self.trajectories if t.fault is None][-4:]
                self.trajectories.append(traj)
            return traj

        return build

    def __call__(self, node: Any) -> None:
        """The tick observer."""
        # The node's law, not the one given at start: the controller command may swap it.
        law = node.law if isinstance(node.law, GuardedController) else self.law
        for guarded in (law, *self.trajectories):
            if guarded is None or not guarded.fault or guarded in self.reported:
                continue
            self.reported.add(guarded)
            node.raise_fault(
                "plugin", f"{guarded.fault}; the built-in controller holds the vehicle"
            )
            if not node.hold():  # on the ground, hovering or landing: it goes on as it was
                _log.debug("hold after a plugin fault: nothing to stop")
        # Given at start (their clock is the controller's), then the node's, switched on
        # at run time by the plant_options command (their clock starts then).
        timed = [(0.0, o) for o in self.plant_options]
        timed += node.plant_options
        if not timed and not self._forcing:
            return
        plant = node.plant
        if self._base is None:
            self._base = np.array(plant.wind, dtype=np.float64)
        force = self._base.copy()
        for t_on, option in timed:
            force += option.force(node.t - t_on, plant.state, node.command)
            if option.fault and option not in self.reported:
                self.reported.add(option)
                node.raise_fault("plugin", f"{option.fault}; its force is off")
        plant.wind[:] = force  # held over the coming tick, as the command is
        self._forcing = bool(timed)  # once all are off, the base wind is put back once

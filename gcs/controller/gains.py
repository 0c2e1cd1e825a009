"""In-flight gain changes: the controller's own limits, and a ramp so a slider jump cannot
kick the vehicle."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from gcs.core.settings import GAIN_LIMITS, ControllerSettings, check_gain

__all__ = ["FLIGHT_GAIN_LIMITS", "GainRamp", "apply_gain_request"]

FloatArray = npt.NDArray[np.float64]

FLIGHT_GAIN_LIMITS: Final = GAIN_LIMITS
"""The ranges accepted from the bus (:data:`gcs.core.settings.GAIN_LIMITS`)."""


def apply_gain_request(
    settings: ControllerSettings, changes: Mapping[str, Any]
) -> ControllerSettings:
    """Validates a gains command with :func:`~gcs.core.settings.check_gain`; returns the new
    settings (all changes or none).

    Every range in :data:`~gcs.core.settings.GAIN_LIMITS` lies inside the gain dataclasses'
    own checks, so a change that passes here always builds.
    """
    if not changes:
        raise ValueError("gains: give at least one gain")
    checked = {name: check_gain(name, value) for name, value in changes.items()}
    return settings.apply(checked)


@dataclasses.dataclass
class GainRamp:
    """Linear blend from the gains in force to new ones over ``duration`` seconds.

    The kernels read gain arrays; :meth:`at` writes the blend into them in place, so a
    ramp costs two small array operations a tick and nothing once it is done.
    """

    current: FloatArray
    start: FloatArray
    target: FloatArray
    t0: float = 0.0
    duration: float = 0.0

    @classmethod
    def holding(cls, values: FloatArray) -> GainRamp:
        """A ramp that is already at ``values``."""
        return cls(values, values.copy(), values.copy())

    def retarget(self, target: FloatArray, t: float, duration: float) -> None:
        """Ramps from wherever the blend is now to ``target``, starting at ``t``."""
        self.start = self.current.copy()
        self.target = target.copy()
        self.t0 = t
        self.duration = duration
        if duration <= 0.0:
            self.current[:] = target

    @property
    def done(self) -> bool:
        """Whether the target is reached."""
        return bool(np.array_equal(self.current, self.target))

    def at(self, t: float) -> None:
        """Writes the gains at time ``t`` (s) into :attr:`current`."""
        if self.duration <= 0.0 or self.done:
            return
        w = min(max((t - self.t0) / self.duration, 0.0), 1.0)
        if w >= 1.0:
            self.current[:] = self.target
        else:
            self.current[:] = self.start + w * (self.target - self.start)

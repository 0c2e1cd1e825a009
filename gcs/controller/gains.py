"""In-flight gain changes: the controller's own limits, and a ramp so a slider jump cannot
kick the vehicle."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from gcs.core.pid import PID_GAIN_NAMES
from gcs.core.smc import GAIN_NAMES
from gcs.sim.settings import OPTION_NAMES, ControllerSettings

__all__ = ["FLIGHT_GAIN_LIMITS", "GainRamp", "apply_gain_request"]

FloatArray = npt.NDArray[np.float64]

# Ranges accepted from the bus, tighter than the core's sanity checks: a gain outside them
# is a typo or a thought experiment, not a tuning step (UI sliders use the same table).
FLIGHT_GAIN_LIMITS: Final[dict[str, tuple[float, float]]] = {
    "lambda_x": (0.1, 20.0),
    "lambda_y": (0.1, 20.0),
    "lambda_z": (0.1, 40.0),
    "lambda_psi": (0.1, 20.0),
    "sigma_x": (0.0, 10.0),
    "sigma_y": (0.0, 10.0),
    "sigma_z": (0.0, 10.0),
    "sigma_psi": (0.0, 10.0),
    "epsilon": (1e-4, 5.0),
    **{name: (0.0, 100.0) for name in PID_GAIN_NAMES},
}


def apply_gain_request(
    settings: ControllerSettings, changes: Mapping[str, Any]
) -> ControllerSettings:
    """Validates a gains command against :data:`FLIGHT_GAIN_LIMITS` and the core's own
    checks; returns the new settings (all changes or none)."""
    if not changes:
        raise ValueError("gains: give at least one gain")
    for name, value in changes.items():
        if name in OPTION_NAMES:
            raise ValueError(f"gains: {name} is a controller option, not a gain")
        if name not in FLIGHT_GAIN_LIMITS:
            allowed = ", ".join(GAIN_NAMES + PID_GAIN_NAMES)
            raise ValueError(f"gains: unknown gain {name!r}; allowed: {allowed}")
        lo, hi = FLIGHT_GAIN_LIMITS[name]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"gains: {name} must be a number in [{lo:g}, {hi:g}], got {value!r}")
        if not lo <= float(value) <= hi:
            raise ValueError(f"gains: {name} must be in [{lo:g}, {hi:g}], got {value!r}")
    try:
        return settings.apply({k: float(v) for k, v in changes.items()})
    except ValueError as exc:
        raise ValueError(f"gains: {exc}") from None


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

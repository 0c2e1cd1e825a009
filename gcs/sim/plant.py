"""The simulated plant: one of the paper's models, integrated tick by tick."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from typing import Literal

import numpy as np
import numpy.typing as npt

from gcs.core.layout import CMD_SIZE, STATE_SIZE
from gcs.core.models import MODEL_NAMES, YAW_INPUT_RATE, YAW_INPUT_TORQUE
from gcs.core.params import FullModelParams, VehicleParams
from gcs.core.vehicle_model import VehicleModel
from gcs.sim._integrator import rk4_tick

__all__ = ["PlantModel", "SimPlant"]

FloatArray = npt.NDArray[np.float64]
PlantModel = Literal["autopilot", "identified", "full"]
YawInput = Literal["torque", "rate"]


def parse_wind(values: Sequence[float]) -> FloatArray:
    """A constant world-frame force (N, 3 values), validated."""
    if len(values) != 3:
        raise ValueError(f"wind must have 3 components X,Y,Z in N, got {len(values)}")
    for axis, v in zip("xyz", values, strict=True):
        if not math.isfinite(v) or abs(v) > 50.0:
            raise ValueError(f"wind {axis} must be in [-50, 50] N, got {v!r}")
    return np.array(values, dtype=np.float64)


class SimPlant:
    """A simulated vehicle.

    Args:
        model: ``autopilot`` (the paper's simulation), ``identified`` (eq 12) or ``full``
            (motor level, eqs 1–11).
        vehicle: Table I parameters of the simulated vehicle.
        full: Rotor constants of the ``full`` model.
        vehicle_model: Coefficients of the ``identified`` model (default: the paper's
            eqs 12 and 13), for example from ``gcs identify``.
        wind: Constant world-frame force, N.
        yaw_input: Which command field drives yaw; default ``torque`` (eq 16) for the
            autopilot and identified models, ``rate`` for the full model.
        ground: Whether the ground at z = 0 carries the vehicle.
        substeps: RK4 sub-steps per tick (10 by default).
    """

    def __init__(
        self,
        model: PlantModel = "autopilot",
        *,
        vehicle: VehicleParams | None = None,
        full: FullModelParams | None = None,
        vehicle_model: VehicleModel | None = None,
        wind: Sequence[float] = (0.0, 0.0, 0.0),
        yaw_input: YawInput | None = None,
        ground: bool = True,
        substeps: int = 10,
    ) -> None:
        if model not in MODEL_NAMES:
            raise ValueError(f"plant must be one of {', '.join(MODEL_NAMES)}, got {model!r}")
        if yaw_input is None:
            yaw_input = "rate" if model == "full" else "torque"
        if yaw_input not in ("torque", "rate"):
            raise ValueError(f"plant yaw_input must be torque or rate, got {yaw_input!r}")
        if isinstance(substeps, bool) or not isinstance(substeps, int) or not 1 <= substeps <= 1000:
            raise ValueError(
                f"plant substeps must be a whole number in [1, 1000], got {substeps!r}"
            )
        self.model: PlantModel = model
        self.vehicle = vehicle or VehicleParams()
        self.full = full or FullModelParams()
        if vehicle_model is not None and model != "identified":
            raise ValueError(f"a vehicle model file flies the identified plant, not {model!r}")
        self.vehicle_model = vehicle_model or VehicleModel()
        self.wind = parse_wind(wind)
        self.yaw_input: YawInput = yaw_input
        self.ground = ground
        self.substeps = substeps
        self.state = np.zeros(STATE_SIZE)
        self._model_id = MODEL_NAMES[model]
        self._yaw_id = YAW_INPUT_RATE if yaw_input == "rate" else YAW_INPUT_TORQUE
        self._vp = self.vehicle.to_array()
        # The identified model's coefficients ride in the full model's slot of the kernels.
        self._fp = self.vehicle_model.to_array() if model == "identified" else self.full.to_array()
        self._cmd = np.zeros(CMD_SIZE)
        self._delays = (
            (self.vehicle_model.roll.delay_ticks, self.vehicle_model.pitch.delay_ticks)
            if model == "identified"
            else (0, 0)
        )
        self._past: deque[tuple[float, float]] = deque(maxlen=max(self._delays) + 1)

    def reset(self, state: FloatArray | None = None) -> None:
        """Puts the vehicle at ``state`` (default: at rest on the ground at the origin)."""
        self.state[:] = 0.0 if state is None else state
        self._past.clear()

    def kernel_args(self) -> tuple[int, FloatArray, FloatArray, FloatArray, int, bool, int]:
        """(model, vehicle, full, wind, yaw_input, ground, substeps) for compiled loops."""
        return (
            self._model_id,
            self._vp,
            self._fp,
            self.wind,
            self._yaw_id,
            self.ground,
            self.substeps,
        )

    def step(self, command: FloatArray, dt: float) -> FloatArray:
        """Holds ``command`` for ``dt`` seconds and returns the new state (a live view)."""
        self._cmd[:] = command
        if self._past.maxlen != 1:  # a delayed autopilot: φd and θd act later (level before)
            self._past.append((float(command[0]), float(command[1])))
            n = len(self._past)
            dr, dp = self._delays
            self._cmd[0] = self._past[n - 1 - dr][0] if dr < n else 0.0
            self._cmd[1] = self._past[n - 1 - dp][1] if dp < n else 0.0
        rk4_tick(
            self._model_id,
            self.state,
            self._cmd,
            self._vp,
            self._fp,
            self.wind,
            self._yaw_id,
            self.ground,
            dt,
            self.substeps,
        )
        return self.state

"""The one small interface every controller offers, and the built-in controllers.

``step(estimate, reference) -> (command, diagnostics)``: arrays in the layouts of
:mod:`gcs.core.layout`. The built-ins run compiled kernels; the returned arrays are the
controller's own buffers, overwritten by the next step (copy them to keep them).
"""

from __future__ import annotations

from typing import Final, Literal, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from gcs.core._jit import kernel
from gcs.core.law_state import LAW_STATE_SIZE, S_INTEGRAL, S_READY
from gcs.core.laws import compensate_autopilot, law_pid_step, law_start, law_step
from gcs.core.layout import CMD_SIZE, DIAG_SIZE
from gcs.core.params import VehicleParams
from gcs.core.pid import PidGains, pid_step, smc_pid_step
from gcs.core.smc import SlidingModeGains, SmcOptions, smc_step

__all__ = [
    "CONTROLLER_KINDS",
    "Controller",
    "ControllerName",
    "KernelController",
    "controller_step",
]

FloatArray = npt.NDArray[np.float64]
ControllerName = Literal[
    "smc",
    "smc-pid",
    "pid",
    "smc-i",
    "stsmc",
    "smc-adaptive",
    "smc-i-pid",
    "stsmc-pid",
    "smc-adaptive-pid",
]

CONTROLLER_SMC: Final = 0
CONTROLLER_SMC_PID: Final = 1
CONTROLLER_PID: Final = 2
# 3–5: the laws of gcs.core.laws on all four axes (LAW_* + 2); 6–8: for x and y, with PID
# for thrust and yaw (LAW_* + 5).
CONTROLLER_KINDS: Final[dict[str, int]] = {
    "smc": CONTROLLER_SMC,
    "smc-pid": CONTROLLER_SMC_PID,
    "pid": CONTROLLER_PID,
    "smc-i": 3,
    "stsmc": 4,
    "smc-adaptive": 5,
    "smc-i-pid": 6,
    "stsmc-pid": 7,
    "smc-adaptive-pid": 8,
}


@runtime_checkable
class Controller(Protocol):
    """What a controller offers the loop that runs it."""

    name: str

    def step(self, estimate: FloatArray, reference: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Computes one tick's command and diagnostics from a state estimate and a
        reference sample."""
        ...

    def reset(self) -> None:
        """Clears internal state (integrators) before a new flight."""
        ...


@kernel
def controller_step(
    kind: int,
    est: FloatArray,
    ref: FloatArray,
    gains: FloatArray,
    pid: FloatArray,
    options: FloatArray,
    vp: FloatArray,
    integral: FloatArray,
    dt: float,
    cmd: FloatArray,
    diag: FloatArray,
) -> None:
    """Runs the built-in controller ``kind`` (``CONTROLLER_KINDS``) for one tick.

    ``integral`` is the law's state (:mod:`gcs.core.law_state`), carried between ticks;
    all zeros after a reset. The autopilot compensation option applies to every law.
    """
    law_start(gains, integral)
    if kind == CONTROLLER_SMC:
        smc_step(est, ref, gains, options, vp, cmd, diag)
    elif kind == CONTROLLER_SMC_PID:
        smc_pid_step(est, ref, gains, pid, options, vp, integral, dt, cmd, diag)
    elif kind == CONTROLLER_PID:
        pid_step(est, ref, pid, options, vp, integral, dt, cmd, diag)
    elif kind <= 5:
        law_step(kind - 2, est, ref, gains, options, vp, integral, dt, cmd, diag)
    else:
        law_pid_step(kind - 5, est, ref, gains, pid, options, vp, integral, dt, cmd, diag)
    compensate_autopilot(cmd, options, integral, dt)
    integral[S_READY] = 1.0


class KernelController:
    """A built-in controller: one of :data:`CONTROLLER_KINDS`.

    Args:
        name: Which law to run.
        gains: Sliding-mode gains (all but ``pid``; the laws beyond the paper read theirs
            from the same object).
        pid_gains: PID gains (used by ``smc-pid`` and ``pid``).
        options: Drag readings, tilt and thrust limits.
        vehicle: The model the controller assumes (mass, drag, Iz).
        rate_hz: Tick rate, Hz (the PID integrators need the tick).
    """

    def __init__(
        self,
        name: ControllerName = "smc",
        *,
        gains: SlidingModeGains | None = None,
        pid_gains: PidGains | None = None,
        options: SmcOptions | None = None,
        vehicle: VehicleParams | None = None,
        rate_hz: float = 120.0,
    ) -> None:
        if name not in CONTROLLER_KINDS:
            raise ValueError(
                f"controller must be one of {', '.join(CONTROLLER_KINDS)}, got {name!r}"
            )
        self.name: str = name
        self.kind = CONTROLLER_KINDS[name]
        self.gains = gains or SlidingModeGains()
        self.pid_gains = pid_gains or PidGains()
        self.options = options or SmcOptions()
        self.vehicle = vehicle or VehicleParams()
        self.dt = 1.0 / rate_hz
        self._gains = self.gains.to_array()
        self._pid = self.pid_gains.to_array()
        self._options = self.options.to_array()
        self._vp = self.vehicle.to_array()
        self._integral = np.zeros(LAW_STATE_SIZE)
        self._cmd = np.zeros(CMD_SIZE)
        self._diag = np.zeros(DIAG_SIZE)

    def set_gains(
        self, gains: SlidingModeGains | None = None, pid_gains: PidGains | None = None
    ) -> None:
        """Replaces gains in place; takes effect at the next step."""
        if gains is not None:
            self.gains = gains
            self._gains[:] = gains.to_array()
        if pid_gains is not None:
            self.pid_gains = pid_gains
            self._pid[:] = pid_gains.to_array()

    def live_gains(self) -> tuple[FloatArray, FloatArray]:
        """The packed sliding-mode and PID gain arrays the kernel reads each step.

        Writing into them changes the next step's gains; an in-flight ramp does this
        rather than rebuilding (and revalidating) gain objects every tick. The ``gains``
        and ``pid_gains`` attributes then keep the last values given to :meth:`set_gains`;
        the caller that writes the arrays owns the truth.
        """
        return self._gains, self._pid

    def reset(self) -> None:
        """Clears the law's state: PID integrators, ∫q̃, v, σ̂ (back to σ at the next step)."""
        self._integral[:] = 0.0

    def new_reference(self) -> None:
        """Clears ``smc-i``'s integral ∫q̃ (and nothing else) after a change of trajectory:
        the offset it learnt belongs to the old reference. Other laws are unaffected."""
        self._integral[S_INTEGRAL : S_INTEGRAL + 4] = 0.0

    def select(self, name: str) -> None:
        """Switches to another built-in law in place, keeping the gain arrays (so a ramp
        or a live gain panel stays attached) and clearing the integrators.

        Raises:
            ValueError: ``name`` is not one of :data:`CONTROLLER_KINDS`.
        """
        if name not in CONTROLLER_KINDS:
            raise ValueError(
                f"controller must be one of {', '.join(CONTROLLER_KINDS)}, got {name!r}"
            )
        self.name = name
        self.kind = CONTROLLER_KINDS[name]
        self.reset()

    def kernel_args(
        self,
    ) -> tuple[int, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, float]:
        """(kind, gains, pid, options, vehicle, integral, dt) for the compiled sim loop."""
        return (self.kind, self._gains, self._pid, self._options, self._vp, self._integral, self.dt)

    def step(self, estimate: FloatArray, reference: FloatArray) -> tuple[FloatArray, FloatArray]:
        """One tick. See :class:`Controller`."""
        controller_step(
            self.kind,
            estimate,
            reference,
            self._gains,
            self._pid,
            self._options,
            self._vp,
            self._integral,
            self.dt,
            self._cmd,
            self._diag,
        )
        return self._cmd, self._diag

"""PID laws: the cascaded PID baseline and the paper's hardware arrangement (SMC for x, y;
PID for thrust and yaw, §III).

Each PID axis asks for an acceleration q̈_d − kp q̃ − ki ∫q̃ − kd dq̃/dt, which goes through
the same thrust (eq 15's outer step) and attitude inversion as the SMC, so the two
controllers differ only in their laws, not in their plumbing.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from gcs.core._jit import kernel
from gcs.core._validate import check_range
from gcs.core.models import P_G, P_MASS
from gcs.core.smc import (
    attitude_from_acceleration,
    drag_compensation,
    guard_command,
    sliding_xy,
    thrust_from_acceleration,
    wrap_angle,
)

__all__ = ["PID_GAIN_NAMES", "PidGains", "pid_step", "pid_z_and_yaw", "smc_pid_step"]

FloatArray = npt.NDArray[np.float64]

PID_GAIN_NAMES = (
    "kp_xy",
    "ki_xy",
    "kd_xy",
    "kp_z",
    "ki_z",
    "kd_z",
    "kp_psi",
    "ki_psi",
    "kd_psi",
    "integral_limit",
)


@dataclasses.dataclass(frozen=True, kw_only=True)
class PidGains:
    """Gains of the PID axes. Not in the paper; tuned here for the autopilot plant.

    The xy pair puts the horizontal loop at ωn = 2 rad/s, ζ ≈ 0.75 (as slow as the SMC's
    λ = 2 surface); z at ωn = 6 rad/s, critically damped; yaw at ωn = 4 rad/s.

    Attributes:
        kp_xy: Proportional gain on x and y error, 1/s^2.
        ki_xy: Integral gain on x and y error, 1/s^3.
        kd_xy: Derivative gain on x and y velocity error, 1/s.
        kp_z: Proportional gain on z, 1/s^2.
        ki_z: Integral gain on z, 1/s^3.
        kd_z: Derivative gain on z, 1/s.
        kp_psi: Proportional gain on yaw, 1/s^2.
        ki_psi: Integral gain on yaw, 1/s^3.
        kd_psi: Derivative gain on yaw rate, 1/s.
        integral_limit: Anti-windup bound on each ∫error, m·s (rad·s for yaw).
    """

    kp_xy: float = 4.0
    ki_xy: float = 0.5
    kd_xy: float = 3.0
    kp_z: float = 36.0
    ki_z: float = 4.0
    kd_z: float = 12.0
    kp_psi: float = 16.0
    ki_psi: float = 0.0
    kd_psi: float = 8.0
    integral_limit: float = 1.0

    def __post_init__(self) -> None:
        for name in PID_GAIN_NAMES:
            check_range("gain", name, getattr(self, name), lo=0.0, hi=1000.0)

    def replace(self, changes: Mapping[str, Any]) -> PidGains:
        """Returns a copy with ``changes`` applied together (all or none)."""
        unknown = sorted(set(changes) - set(PID_GAIN_NAMES))
        if unknown:
            raise ValueError(
                f"gain {unknown[0]!r} is unknown; allowed: {', '.join(PID_GAIN_NAMES)}"
            )
        return dataclasses.replace(self, **dict(changes))

    def as_dict(self) -> dict[str, float]:
        """Every gain by name."""
        return {name: float(getattr(self, name)) for name in PID_GAIN_NAMES}

    def to_array(self) -> FloatArray:
        """Packed for the kernels, in ``PID_GAIN_NAMES`` order."""
        return np.array([getattr(self, name) for name in PID_GAIN_NAMES], dtype=np.float64)


@kernel
def _pid_axis(
    err: float,
    err_dot: float,
    acc_d: float,
    kp: float,
    ki: float,
    kd: float,
    integral: FloatArray,
    axis: int,
    limit: float,
    dt: float,
) -> float:
    """Updates ∫err (clamped) and returns the PID acceleration demand."""
    i = integral[axis] + err * dt
    # A non-finite error (a difference of two huge angles overflows) is not integrated:
    # the integrator carries to the next tick, and one bad sample must not poison it.
    i = min(max(i, -limit), limit) if np.isfinite(i) else integral[axis]
    integral[axis] = i
    return float(acc_d - kp * err - ki * i - kd * err_dot)


@kernel
def pid_z_and_yaw(
    est: FloatArray,
    ref: FloatArray,
    pid: FloatArray,
    options: FloatArray,
    vp: FloatArray,
    integral: FloatArray,
    dt: float,
    cmd: FloatArray,
    diag: FloatArray,
) -> float:
    """Thrust and yaw by PID (the paper's hardware loops); returns the clipped u1."""
    mass, g = vp[0], vp[1]
    ez, ez_dot = est[2] - ref[2], est[5] - ref[5]
    acc_z = _pid_axis(ez, ez_dot, ref[8], pid[3], pid[4], pid[5], integral, 2, pid[9], dt)
    if options[1] == 1.0:
        acc_z += vp[8] * est[5] / mass  # the z_drag option, as for the SMC
    u1 = thrust_from_acceleration(acc_z, est[6], est[7], mass, g, options[3], options[4])
    e_psi, e_psi_dot = wrap_angle(est[8] - ref[9]), est[11] - ref[10]
    acc_psi = _pid_axis(e_psi, e_psi_dot, ref[11], pid[6], pid[7], pid[8], integral, 3, pid[9], dt)
    cmd[3] = u1
    cmd[4] = vp[5] * acc_psi + vp[11] * est[11]
    # A rate autopilot gets the rate at which the PD part alone would be satisfied.
    cmd[2] = ref[10] - (pid[6] / pid[8] if pid[8] > 0.0 else 1.0) * e_psi
    for k in (2, 3):
        diag[k] = 0.0
        diag[4 + k] = 0.0
        diag[12 + k] = 0.0
    diag[10] = acc_z
    diag[11] = acc_psi
    return u1


@kernel
def pid_step(
    est: FloatArray,
    ref: FloatArray,
    pid: FloatArray,
    options: FloatArray,
    vp: FloatArray,
    integral: FloatArray,
    dt: float,
    cmd: FloatArray,
    diag: FloatArray,
) -> None:
    """One tick of the cascaded PID baseline on all four axes.

    Position PID → acceleration demand → thrust and attitude (as for the SMC) → the
    autopilot's attitude loop. ``integral`` (4 values: x, y, z, ψ) carries the
    integrators between ticks; ``dt`` is the tick, s. Diagnostics put the PID demand
    in the equivalent column and zeros for s, sat(s) and the switching part.
    """
    mass = vp[0]
    u1 = pid_z_and_yaw(est, ref, pid, options, vp, integral, dt, cmd, diag)
    acc_x = _pid_axis(
        est[0] - ref[0],
        est[3] - ref[3],
        ref[6],
        pid[0],
        pid[1],
        pid[2],
        integral,
        0,
        pid[9],
        dt,
    ) + drag_compensation(options[0], vp[6], est[3], mass)
    acc_y = _pid_axis(
        est[1] - ref[1],
        est[4] - ref[4],
        ref[7],
        pid[0],
        pid[1],
        pid[2],
        integral,
        1,
        pid[9],
        dt,
    ) + drag_compensation(options[0], vp[7], est[4], mass)
    cmd[0], cmd[1] = attitude_from_acceleration(acc_x, acc_y, u1, est[8], mass, options[2])
    for k in (0, 1):
        diag[k] = 0.0
        diag[4 + k] = 0.0
        diag[12 + k] = 0.0
    diag[8] = acc_x
    diag[9] = acc_y
    guard_command(cmd, diag, mass * vp[1])


@kernel
def smc_pid_step(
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
    """One tick of the paper's hardware arrangement: SMC (eqs 14, 17, 18) for x and y,
    PID for thrust and yaw."""
    u1 = pid_z_and_yaw(est, ref, pid, options, vp, integral, dt, cmd, diag)
    sliding_xy(est, ref, gains, options, vp, u1, cmd, diag)
    guard_command(cmd, diag, vp[P_MASS] * vp[P_G])

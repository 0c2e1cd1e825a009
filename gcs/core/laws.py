"""The laws beyond the paper's boundary layer, in the plumbing of eqs 14–20.

``smc-i`` (:mod:`gcs.core.smc_integral`), ``stsmc`` (:mod:`gcs.core.stsmc`) and
``smc-adaptive`` (:mod:`gcs.core.smc_adaptive`) change only each axis' sliding variable
and switching part. The thrust (eq 15), the x and y demands (eqs 17–18), the exact
attitude inversion (erratum 5), the yaw torque (eq 16) and the non-finite guard are
those of :mod:`gcs.core.smc`. Each law also runs in the paper's hardware arrangement
(``smc-i-pid`` …: the law for x and y, PID for thrust and yaw).

:func:`compensate_autopilot` is an option of every built-in law: it undoes the
attitude loop's DC gain (eq 13 delivers 0.669 of a roll command, 0.728 of a pitch
command) and, optionally, adds the lead of its damping.
"""

from __future__ import annotations

from typing import Final

import numpy as np
import numpy.typing as npt

from gcs.core._jit import kernel
from gcs.core.angles import wrap_angle
from gcs.core.law_state import S_INTEGRAL, S_PREV_ANGLES, S_READY, S_SIGMA, S_V
from gcs.core.layout import PHI, PSI, PSI_DOT, THETA, VX, VY, VZ, X, Y, Z
from gcs.core.models import (
    P_G,
    P_IZ,
    P_KFAZ,
    P_KFTX,
    P_KFTY,
    P_KFTZ,
    P_MASS,
    PITCH_DAMPING,
    PITCH_STIFFNESS,
    ROLL_DAMPING,
    ROLL_STIFFNESS,
)
from gcs.core.pid import pid_z_and_yaw
from gcs.core.smc import (
    G_EPSILON,
    G_GAMMA,
    G_K1,
    G_K2,
    G_LAMBDA_I,
    G_RHO,
    G_SIGMA_MAX,
    G_SIGMA_MIN,
    G_SIGMA_X,
    O_AP_COMP,
    O_AP_PITCH_GAIN,
    O_AP_ROLL_GAIN,
    O_THRUST_MAX,
    O_THRUST_MIN,
    O_TILT_MAX,
    O_XY_DRAG,
    O_Z_DRAG,
    attitude_from_acceleration,
    drag_compensation,
    guard_command,
    sliding_axis,
    thrust_from_acceleration,
)
from gcs.core.smc_adaptive import adaptive_axis
from gcs.core.smc_integral import integral_axis
from gcs.core.stsmc import twisting_axis

__all__ = [
    "LAW_ADAPTIVE",
    "LAW_CLASSIC",
    "LAW_INTEGRAL",
    "LAW_SUPER_TWISTING",
    "compensate_autopilot",
    "law_axis",
    "law_pid_step",
    "law_start",
    "law_step",
    "law_xy",
]

FloatArray = npt.NDArray[np.float64]

LAW_CLASSIC: Final = 0
LAW_INTEGRAL: Final = 1
LAW_SUPER_TWISTING: Final = 2
LAW_ADAPTIVE: Final = 3

# Lead of eq 13: φ̈ + 2ζωn φ̇ + ωn² φ = K ωn² φd, so commanding
# φd = (φ_want + (2ζωn/ωn²)·φ̇_want)/K cancels the damping's lag (the φ̈ term is dropped).
ROLL_LEAD_S: Final = ROLL_DAMPING / ROLL_STIFFNESS  # 0.111 s
PITCH_LEAD_S: Final = PITCH_DAMPING / PITCH_STIFFNESS  # 0.169 s
LEAD_RATIO: Final = 2.0  # T/τ of the lead-lag: its gain on noise (high frequencies)


@kernel
def law_axis(
    law: int,
    axis: int,
    err: float,
    err_dot: float,
    acc_d: float,
    gains: FloatArray,
    state: FloatArray,
    dt: float,
) -> tuple[float, float, float, float]:
    """One axis (0 x, 1 y, 2 z, 3 ψ) of law ``law``: (s, switching function, equivalent
    part, switching part), as :func:`gcs.core.smc.sliding_axis`."""
    lam, sigma, eps = gains[axis], gains[G_SIGMA_X + axis], gains[G_EPSILON]
    if law == LAW_INTEGRAL:
        return integral_axis(
            err, err_dot, acc_d, lam, gains[G_LAMBDA_I + axis], sigma, eps, state,
            S_INTEGRAL + axis, dt,
        )  # fmt: skip
    if law == LAW_SUPER_TWISTING:
        return twisting_axis(
            err, err_dot, acc_d, lam, gains[G_K1 + axis], gains[G_K2 + axis], state,
            S_V + axis, dt,
        )  # fmt: skip
    if law == LAW_ADAPTIVE:
        return adaptive_axis(
            err, err_dot, acc_d, lam, sigma, eps, gains[G_GAMMA], gains[G_RHO],
            gains[G_SIGMA_MIN], gains[G_SIGMA_MAX], state, S_SIGMA + axis, dt,
        )  # fmt: skip
    return sliding_axis(err, err_dot, acc_d, lam, sigma, eps)


@kernel
def law_start(gains: FloatArray, state: FloatArray) -> None:
    """Fills the start values a reset state lacks: σ̂ = each axis' σ (within its bounds)."""
    if state[S_READY] != 0.0:
        return
    for axis in range(4):
        sig = min(max(gains[G_SIGMA_X + axis], gains[G_SIGMA_MIN]), gains[G_SIGMA_MAX])
        state[S_SIGMA + axis] = sig


@kernel
def law_xy(
    law: int,
    est: FloatArray,
    ref: FloatArray,
    gains: FloatArray,
    options: FloatArray,
    vp: FloatArray,
    u1: float,
    state: FloatArray,
    dt: float,
    cmd: FloatArray,
    diag: FloatArray,
) -> None:
    """Eqs 17–18 and the attitude inversion for x and y under ``law`` (as
    :func:`gcs.core.smc.sliding_xy`)."""
    mass = vp[P_MASS]
    s_x, sat_x, eq_x, sw_x = law_axis(
        law, 0, est[X] - ref[0], est[VX] - ref[3], ref[6], gains, state, dt
    )
    eq_x += drag_compensation(options[O_XY_DRAG], vp[P_KFTX], est[VX], mass)
    s_y, sat_y, eq_y, sw_y = law_axis(
        law, 1, est[Y] - ref[1], est[VY] - ref[4], ref[7], gains, state, dt
    )
    eq_y += drag_compensation(options[O_XY_DRAG], vp[P_KFTY], est[VY], mass)
    cmd[0], cmd[1] = attitude_from_acceleration(
        eq_x + sw_x, eq_y + sw_y, u1, est[PSI], mass, options[O_TILT_MAX]
    )
    diag[0], diag[1] = s_x, s_y
    diag[4], diag[5] = sat_x, sat_y
    diag[8], diag[9] = eq_x, eq_y
    diag[12], diag[13] = sw_x, sw_y


@kernel
def law_step(
    law: int,
    est: FloatArray,
    ref: FloatArray,
    gains: FloatArray,
    options: FloatArray,
    vp: FloatArray,
    state: FloatArray,
    dt: float,
    cmd: FloatArray,
    diag: FloatArray,
) -> None:
    """One tick of ``law`` on all four axes (as :func:`gcs.core.smc.smc_step`).

    Args:
        law: ``LAW_*``.
        est: State estimate (layout STATE).
        ref: Reference sample (layout REF).
        gains: ``SlidingModeGains.to_array()``.
        options: ``SmcOptions.to_array()``.
        vp: ``VehicleParams.to_array()``.
        state: The law's state (:mod:`gcs.core.law_state`), updated in place.
        dt: Tick, s.
        cmd: Output command (layout CMD).
        diag: Output diagnostics (layout DIAG).
    """
    mass, g = vp[P_MASS], vp[P_G]
    s_z, sat_z, eq_z, sw_z = law_axis(
        law, 2, est[Z] - ref[2], est[VZ] - ref[5], ref[8], gains, state, dt
    )
    if options[O_Z_DRAG] == 1.0:
        eq_z += vp[P_KFTZ] * est[VZ] / mass
    u1 = thrust_from_acceleration(
        eq_z + sw_z, est[PHI], est[THETA], mass, g, options[O_THRUST_MIN], options[O_THRUST_MAX]
    )
    law_xy(law, est, ref, gains, options, vp, u1, state, dt, cmd, diag)
    psi_err = wrap_angle(est[PSI] - ref[9])
    s_p, sat_p, eq_p, sw_p = law_axis(
        law, 3, psi_err, est[PSI_DOT] - ref[10], ref[11], gains, state, dt
    )
    eq_p += vp[P_KFAZ] / vp[P_IZ] * est[PSI_DOT]
    cmd[2] = ref[10] - gains[3] * psi_err
    cmd[3] = u1
    cmd[4] = vp[P_IZ] * (eq_p + sw_p)
    diag[2], diag[3] = s_z, s_p
    diag[6], diag[7] = sat_z, sat_p
    diag[10], diag[11] = eq_z, eq_p
    diag[14], diag[15] = sw_z, sw_p
    guard_command(cmd, diag, mass * g)


@kernel
def law_pid_step(
    law: int,
    est: FloatArray,
    ref: FloatArray,
    gains: FloatArray,
    pid: FloatArray,
    options: FloatArray,
    vp: FloatArray,
    state: FloatArray,
    dt: float,
    cmd: FloatArray,
    diag: FloatArray,
) -> None:
    """The paper's hardware arrangement under ``law``: the law for x and y, PID for thrust
    and yaw (as :func:`gcs.core.pid.smc_pid_step`)."""
    u1 = pid_z_and_yaw(est, ref, pid, options, vp, state, dt, cmd, diag)
    law_xy(law, est, ref, gains, options, vp, u1, state, dt, cmd, diag)
    guard_command(cmd, diag, vp[P_MASS] * vp[P_G])


@kernel
def _lead(u: float, lag: float, lead_s: float, dt: float) -> tuple[float, float]:
    """Lead-lag (1 + T·p)/(1 + τ·p), τ = T/LEAD_RATIO, as T/τ·u + (1 − T/τ)·lowpass(u).

    Returns (output, the low-pass's next value)."""
    tau = lead_s / LEAD_RATIO
    nxt = lag + dt / (tau + dt) * (u - lag)
    return LEAD_RATIO * u + (1.0 - LEAD_RATIO) * nxt, nxt


@kernel
def compensate_autopilot(
    cmd: FloatArray, options: FloatArray, state: FloatArray, dt: float
) -> None:
    """Pre-scales φd, θd in ``cmd`` by the inverse of the attitude loop's DC gain.

    ``dc``: φd ← φd/K_φ, θd ← θd/K_θ, so that eq 13 settles at the angle the law asked
    for. ``lead``: the angle asked for goes first through the lead-lag
    (1 + T·p)/(1 + τ·p), T = 2ζ/ωn of eq 13 (0.111 s roll, 0.169 s pitch), τ = T/2, which
    cancels most of the loop's phase lag while amplifying noise at most 2×. The result is
    clipped to the tilt limit again. Off (the default), ``cmd`` is untouched.
    """
    mode = options[O_AP_COMP]
    if mode == 0.0:
        return
    phi, theta = cmd[0], cmd[1]
    if mode == 2.0:
        if state[S_READY] == 0.0:
            state[S_PREV_ANGLES], state[S_PREV_ANGLES + 1] = phi, theta
        phi, state[S_PREV_ANGLES] = _lead(phi, state[S_PREV_ANGLES], ROLL_LEAD_S, dt)
        theta, state[S_PREV_ANGLES + 1] = _lead(theta, state[S_PREV_ANGLES + 1], PITCH_LEAD_S, dt)
    tilt = options[O_TILT_MAX]
    cmd[0] = min(max(phi / options[O_AP_ROLL_GAIN], -tilt), tilt)
    cmd[1] = min(max(theta / options[O_AP_PITCH_GAIN], -tilt), tilt)

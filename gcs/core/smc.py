"""The sliding-mode controller of the paper (eqs 14–18, exact inversion for eqs 19–20).

Per axis q ∈ {x, y, z, ψ} with error q̃ = q − q_d (ψ̃ wrapped to [−π, π)):

* eq 14, the sliding surface: s_q = dq̃/dt + λ_q q̃;
* the smoothed switching function sat(s) = s/(|s| + ε);
* the acceleration demand q̈_d − λ_q dq̃/dt − σ_q sat(s_q) (+ drag), which makes
  ṡ = −σ sat(s) on the model and so V = ½s² decrease outside the boundary layer;
* eq 15 turns the z demand into thrust u1 (clipped), eqs 17–18 the x and y demands into
  u_x, u_y with the *clipped* u1, and the exact inversion of
  u_x = CφSθCψ + SφSψ, u_y = CφSθSψ − SφCψ (erratum 5) gives φd and θd;
* eq 16 gives the yaw torque u4; a rate autopilot gets the rate that puts ψ on its
  surface, ψ̇d − λψ ψ̃.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from gcs.core._jit import kernel
from gcs.core._validate import check_range
from gcs.core.angles import wrap_angle
from gcs.core.layout import DIAG_GUARD, PHI, PSI, PSI_DOT, THETA, VX, VY, VZ, X, Y, Z
from gcs.core.models import (
    P_G,
    P_IZ,
    P_KFAZ,
    P_KFTX,
    P_KFTY,
    P_KFTZ,
    P_MASS,
    PITCH_INPUT,
    PITCH_STIFFNESS,
    ROLL_INPUT,
    ROLL_STIFFNESS,
)

__all__ = [
    "ALL_GAIN_NAMES",
    "AUTOPILOT_COMPENSATION_MODES",
    "GAIN_NAMES",
    "LAW_GAIN_LIMITS",
    "LAW_GAIN_NAMES",
    "LAW_GAIN_SYMBOLS",
    "XY_DRAG_MODES",
    "SlidingModeGains",
    "SmcOptions",
    "attitude_from_acceleration",
    "sat",
    "sliding_axis",
    "smc_step",
    "thrust_from_acceleration",
    "wrap_angle",
]

FloatArray = npt.NDArray[np.float64]

# Packed gains (SlidingModeGains.to_array) and options (SmcOptions.to_array).
G_LAMBDA_X, G_LAMBDA_Y, G_LAMBDA_Z, G_LAMBDA_PSI = 0, 1, 2, 3
G_SIGMA_X, G_SIGMA_Y, G_SIGMA_Z, G_SIGMA_PSI = 4, 5, 6, 7
G_EPSILON = 8
# The gains of the laws beyond the paper (gcs.core.laws), packed after Table I's nine.
G_LAMBDA_I = 9  # + axis (x, y, z, ψ)
G_K1 = 13  # + axis
G_K2 = 17  # + axis
G_GAMMA, G_RHO, G_SIGMA_MIN, G_SIGMA_MAX = 21, 22, 23, 24
O_XY_DRAG, O_Z_DRAG, O_TILT_MAX, O_THRUST_MIN, O_THRUST_MAX = 0, 1, 2, 3, 4
O_AP_COMP, O_AP_ROLL_GAIN, O_AP_PITCH_GAIN = 5, 6, 7

GAIN_NAMES = (
    "lambda_x",
    "lambda_y",
    "lambda_z",
    "lambda_psi",
    "sigma_x",
    "sigma_y",
    "sigma_z",
    "sigma_psi",
    "epsilon",
)
_AXES = ("x", "y", "z", "psi")
LAW_GAIN_NAMES = (
    *(f"lambda_i_{a}" for a in _AXES),
    *(f"k1_{a}" for a in _AXES),
    *(f"k2_{a}" for a in _AXES),
    "gamma",
    "rho",
    "sigma_min",
    "sigma_max",
)
"""Gains of ``smc-i`` (λᵢ), ``stsmc`` (k₁, k₂) and ``smc-adaptive`` (γ, ρ, σmin, σmax)."""
ALL_GAIN_NAMES = GAIN_NAMES + LAW_GAIN_NAMES
_SUB = {"x": "x", "y": "y", "z": "z", "psi": "ψ"}
LAW_GAIN_SYMBOLS: dict[str, str] = {
    **{f"lambda_i_{a}": f"λi{_SUB[a]}" for a in _AXES},
    **{f"k1_{a}": f"k1{_SUB[a]}" for a in _AXES},
    **{f"k2_{a}": f"k2{_SUB[a]}" for a in _AXES},
    "gamma": "γ",
    "rho": "ρ",
    "sigma_min": "σmin",
    "sigma_max": "σmax",
}
"""The paper-style symbols of :data:`LAW_GAIN_NAMES` (for sliders and typed gains)."""
LAW_GAIN_LIMITS: dict[str, tuple[float, float]] = {
    **{f"lambda_i_{a}": (0.0, 100.0) for a in _AXES},
    **{f"k1_{a}": (0.0, 20.0) for a in _AXES},
    **{f"k2_{a}": (0.0, 50.0) for a in _AXES},
    "gamma": (0.0, 50.0),
    "rho": (0.0, 10.0),
    "sigma_min": (0.0, 10.0),
    "sigma_max": (0.0, 10.0),
}
"""Ranges accepted in flight (the gains command, sliders), tighter than the core's checks."""
LAMBDA_MAX = 1000.0
SIGMA_MAX = 1000.0
EPSILON_MAX = 100.0


@dataclasses.dataclass(frozen=True, kw_only=True)
class SlidingModeGains:
    """Sliding-mode gains by their paper names (defaults: Table I).

    Attributes:
        lambda_x: λx, slope of the x sliding surface, 1/s.
        lambda_y: λy, 1/s.
        lambda_z: λz, 1/s.
        lambda_psi: λψ, 1/s.
        sigma_x: σx, switching gain, m/s^2.
        sigma_y: σy, m/s^2.
        sigma_z: σz, m/s^2.
        sigma_psi: σψ, rad/s^2.
        epsilon: ε, smoothing of sign(s) ≈ s/(|s|+ε), in the units of s.
        lambda_i_x: λᵢx, integral slope of ``smc-i``'s surface s = ė + λe + λᵢ∫e, 1/s^2
            (default λ²/2: the error on the surface has ζ = 1/√2).
        lambda_i_y: λᵢy, 1/s^2.
        lambda_i_z: λᵢz, 1/s^2.
        lambda_i_psi: λᵢψ, 1/s^2.
        k1_x: k₁x, ``stsmc``'s gain on |s|^½·sign(s), m^½/s^(3/2) (acceleration per √(m/s)).
        k1_y: k₁y.
        k1_z: k₁z.
        k1_psi: k₁ψ.
        k2_x: k₂x, ``stsmc``'s integral gain: v̇ = −k₂·sign(s), m/s^3.
        k2_y: k₂y.
        k2_z: k₂z.
        k2_psi: k₂ψ.
        gamma: γ, ``smc-adaptive``'s rate σ̇ = γ·|s| outside the boundary layer, 1/s.
        rho: ρ, leakage of σ̂ back toward each axis' σ, 1/s.
        sigma_min: Lower bound on the adapted σ̂, m/s^2.
        sigma_max: Upper bound on the adapted σ̂, m/s^2; it wins over ``sigma_min`` when the
            two cross (so that each gain can be tuned alone, in any order).
    """

    lambda_x: float = 2.0
    lambda_y: float = 2.0
    lambda_z: float = 10.0
    lambda_psi: float = 2.0
    sigma_x: float = 1.5
    sigma_y: float = 1.5
    sigma_z: float = 1.0
    sigma_psi: float = 1.5
    epsilon: float = 0.5
    lambda_i_x: float = 2.0
    lambda_i_y: float = 2.0
    lambda_i_z: float = 50.0
    lambda_i_psi: float = 2.0
    k1_x: float = 1.0
    k1_y: float = 1.0
    k1_z: float = 3.0
    k1_psi: float = 1.0
    k2_x: float = 0.3
    k2_y: float = 0.3
    k2_z: float = 2.0
    k2_psi: float = 0.3
    gamma: float = 2.0
    rho: float = 0.2
    sigma_min: float = 0.5
    sigma_max: float = 5.0

    def __post_init__(self) -> None:
        for name in GAIN_NAMES[:4]:
            check_range("gain", name, getattr(self, name), lo=0.0, hi=LAMBDA_MAX, lo_open=True)
        for name in GAIN_NAMES[4:8]:
            check_range("gain", name, getattr(self, name), lo=0.0, hi=SIGMA_MAX)
        check_range("gain", "epsilon", self.epsilon, lo=0.0, hi=EPSILON_MAX, lo_open=True)
        for name in LAW_GAIN_NAMES:
            check_range("gain", name, getattr(self, name), lo=0.0, hi=SIGMA_MAX)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The gain names: Table I's in the paper's order, then the laws' beyond it."""
        return ALL_GAIN_NAMES

    def replace(self, changes: Mapping[str, Any]) -> SlidingModeGains:
        """Returns a copy with ``changes`` applied together (all or none)."""
        unknown = sorted(set(changes) - set(ALL_GAIN_NAMES))
        if unknown:
            raise ValueError(
                f"gain {unknown[0]!r} is unknown; allowed: {', '.join(ALL_GAIN_NAMES)}"
            )
        return dataclasses.replace(self, **dict(changes))

    def as_dict(self) -> dict[str, float]:
        """Every gain by its paper name (Table I's, then the laws' beyond it)."""
        return {name: float(getattr(self, name)) for name in ALL_GAIN_NAMES}

    def to_array(self) -> FloatArray:
        """Packed for the kernels: Table I's in the paper's order, then the laws' gains."""
        return np.array([getattr(self, name) for name in ALL_GAIN_NAMES], dtype=np.float64)


XY_DRAG_MODES = {"off": 0, "per_mass": 1, "printed": 2}
XyDrag = Literal["off", "per_mass", "printed"]
AUTOPILOT_COMPENSATION_MODES = {"off": 0, "dc": 1, "lead": 2}
AutopilotCompensation = Literal["off", "dc", "lead"]
# The DC gains of eq 13's attitude loops (erratum 2's sign): the angle the autopilot
# settles at per radian commanded.
ROLL_DC_GAIN = ROLL_INPUT / ROLL_STIFFNESS  # 0.669
PITCH_DC_GAIN = PITCH_INPUT / PITCH_STIFFNESS  # 0.728


@dataclasses.dataclass(frozen=True, kw_only=True)
class SmcOptions:
    """Choices the paper leaves open or prints ambiguously (docs/paper.md, errata 3, 4, 6).

    Attributes:
        xy_drag: Drag compensation in eqs 17–18: ``per_mass`` adds Kft·ẋ/m (the
            dimensionally consistent reading, default), ``printed`` adds Kft·ẋ as
            printed, ``off`` adds nothing.
        z_drag: Whether eq 15 gets the Kftz·ż/m term it lacks in the paper.
        tilt_max_deg: Limit on each of φd and θd, degrees, in (0, 80].
        thrust_min: Lower thrust limit as a multiple of m·g.
        thrust_max: Upper thrust limit as a multiple of m·g.
        autopilot_compensation: ``off`` (default: the paper's controller, which assumes an
            attitude loop of unit gain), ``dc`` pre-scales φd and θd by the inverse of the
            attitude loop's DC gain, ``lead`` also adds the lead term of eq 13's damping
            (see :func:`gcs.core.laws.compensate_autopilot`).
        ap_roll_gain: The roll loop's DC gain, settled φ per commanded φd (eq 13: 0.669).
        ap_pitch_gain: The pitch loop's DC gain (eq 13: 0.728).
    """

    xy_drag: XyDrag = "per_mass"
    z_drag: bool = False
    tilt_max_deg: float = 30.0
    thrust_min: float = 0.1
    thrust_max: float = 2.5
    autopilot_compensation: AutopilotCompensation = "off"
    ap_roll_gain: float = ROLL_DC_GAIN
    ap_pitch_gain: float = PITCH_DC_GAIN

    def __post_init__(self) -> None:
        if not isinstance(self.xy_drag, str) or self.xy_drag not in XY_DRAG_MODES:
            raise ValueError(
                f"option xy_drag must be one of {', '.join(XY_DRAG_MODES)}, got {self.xy_drag!r}"
            )
        if not isinstance(self.z_drag, bool):
            raise ValueError(f"option z_drag must be true or false, got {self.z_drag!r}")
        check_range("option", "tilt_max_deg", self.tilt_max_deg, lo=0.0, hi=80.0, lo_open=True)
        check_range("option", "thrust_min", self.thrust_min, lo=0.0, hi=1.0, hi_open=True)
        check_range("option", "thrust_max", self.thrust_max, lo=1.0, hi=10.0, lo_open=True)
        mode = self.autopilot_compensation
        if not isinstance(mode, str) or mode not in AUTOPILOT_COMPENSATION_MODES:
            raise ValueError(
                "option autopilot_compensation must be one of "
                f"{', '.join(AUTOPILOT_COMPENSATION_MODES)}, got {mode!r}"
            )
        check_range("option", "ap_roll_gain", self.ap_roll_gain, lo=0.1, hi=10.0)
        check_range("option", "ap_pitch_gain", self.ap_pitch_gain, lo=0.1, hi=10.0)

    def to_array(self) -> FloatArray:
        """Packed for the kernels: [xy_drag, z_drag, tilt_max rad, thrust_min, thrust_max,
        autopilot_compensation, ap_roll_gain, ap_pitch_gain]."""
        return np.array(
            [
                XY_DRAG_MODES[self.xy_drag],
                1.0 if self.z_drag else 0.0,
                math.radians(self.tilt_max_deg),
                self.thrust_min,
                self.thrust_max,
                AUTOPILOT_COMPENSATION_MODES[self.autopilot_compensation],
                self.ap_roll_gain,
                self.ap_pitch_gain,
            ],
            dtype=np.float64,
        )


# Below this, 1/(cos φ cos θ) in eq 15 would ask for huge thrust from a badly tilted
# estimate; cos(60°)² bounds the compensation at 4x (the thrust clip acts after it).
COS_TILT_FLOOR = 0.25


@kernel
def sat(s: float, epsilon: float) -> float:
    """The paper's smoothed sign: sign(s) ≈ s/(|s| + ε)."""
    return s / (abs(s) + epsilon)


@kernel
def sliding_axis(
    err: float, err_dot: float, acc_d: float, lam: float, sigma: float, epsilon: float
) -> tuple[float, float, float, float]:
    """One axis of eqs 14–18.

    Returns:
        (s, sat(s), equivalent part q̈_d − λ q̃̇, switching part −σ sat(s)); the last
        two are accelerations in the axis' units.
    """
    s = err_dot + lam * err
    sw = sat(s, epsilon)
    return s, sw, acc_d - lam * err_dot, -sigma * sw


@kernel
def thrust_from_acceleration(
    acc_z: float, phi: float, theta: float, mass: float, g: float, lo: float, hi: float
) -> float:
    """Eq 15's outer step: u1 = m·(z̈ demand + g)/(cos φ cos θ), clipped to [lo, hi]·m·g.

    ``acc_z`` excludes g.
    """
    c = max(math.cos(phi) * math.cos(theta), COS_TILT_FLOOR)
    u1 = mass * (acc_z + g) / c
    return min(max(u1, lo * mass * g), hi * mass * g)


@kernel
def attitude_from_acceleration(
    acc_x: float, acc_y: float, u1: float, psi: float, mass: float, tilt_max: float
) -> tuple[float, float]:
    """Eqs 17–18 and the exact inversion that replaces eqs 19–20.

    u_x = m·acc_x/u1 and u_y = m·acc_y/u1 are the x, y components of the thrust
    direction that produces the demanded accelerations. Solving
    u_x = CφSθCψ + SφSψ, u_y = CφSθSψ − SφCψ gives
    φd = asin(u_x Sψ − u_y Cψ) and θd = asin((u_x Cψ + u_y Sψ)/cos φd). Each angle is
    clipped to ±tilt_max; θd is solved with the clipped φd, the one the vehicle flies.
    """
    ux = mass * acc_x / u1
    uy = mass * acc_y / u1
    sps, cps = math.sin(psi), math.cos(psi)
    a = min(max(ux * sps - uy * cps, -1.0), 1.0)
    phi_d = min(max(math.asin(a), -tilt_max), tilt_max)
    b = min(max((ux * cps + uy * sps) / math.cos(phi_d), -1.0), 1.0)
    theta_d = min(max(math.asin(b), -tilt_max), tilt_max)
    return phi_d, theta_d


@kernel
def drag_compensation(mode: float, K: float, v: float, mass: float) -> float:
    """The drag term of eqs 17–18 in the chosen reading (``XY_DRAG_MODES``)."""
    if mode == 1.0:
        return K * v / mass
    if mode == 2.0:
        return K * v
    return 0.0


@kernel
def guard_command(cmd: FloatArray, diag: FloatArray, hover_thrust: float) -> None:
    """Replaces a command holding a non-finite value with level attitude at hover thrust.

    Nothing non-finite may reach an autopilot. Diagnostics that are not finite (an
    overflowing s from an absurd estimate, say) are zeroed so they can be logged and sent
    as JSON; the guard flag records a replaced command.
    """
    bad = False
    for i in range(cmd.shape[0]):
        if not math.isfinite(cmd[i]):
            bad = True
    for i in range(diag.shape[0]):
        if not math.isfinite(diag[i]):
            diag[i] = 0.0
    if bad:
        cmd[0] = 0.0
        cmd[1] = 0.0
        cmd[2] = 0.0
        cmd[3] = hover_thrust
        cmd[4] = 0.0
    diag[DIAG_GUARD] = 1.0 if bad else 0.0


@kernel
def sliding_xy(
    est: FloatArray,
    ref: FloatArray,
    gains: FloatArray,
    options: FloatArray,
    vp: FloatArray,
    u1: float,
    cmd: FloatArray,
    diag: FloatArray,
) -> None:
    """Eqs 14, 17 and 18 for x and y with the clipped thrust ``u1``: writes φd and θd into
    ``cmd`` and the x, y columns of ``diag`` (shared by ``smc`` and ``smc-pid``)."""
    mass, eps = vp[P_MASS], gains[G_EPSILON]
    s_x, sat_x, eq_x, sw_x = sliding_axis(
        est[X] - ref[0], est[VX] - ref[3], ref[6], gains[G_LAMBDA_X], gains[G_SIGMA_X], eps
    )
    eq_x += drag_compensation(options[O_XY_DRAG], vp[P_KFTX], est[VX], mass)
    s_y, sat_y, eq_y, sw_y = sliding_axis(
        est[Y] - ref[1], est[VY] - ref[4], ref[7], gains[G_LAMBDA_Y], gains[G_SIGMA_Y], eps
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
def smc_step(
    est: FloatArray,
    ref: FloatArray,
    gains: FloatArray,
    options: FloatArray,
    vp: FloatArray,
    cmd: FloatArray,
    diag: FloatArray,
) -> None:
    """One tick of the all-SMC controller (x, y, z, ψ), written into ``cmd`` and ``diag``.

    Args:
        est: State estimate (layout STATE).
        ref: Reference sample (layout REF).
        gains: ``SlidingModeGains.to_array()``.
        options: ``SmcOptions.to_array()``.
        vp: ``VehicleParams.to_array()``: the model the controller assumes.
        cmd: Output command (layout CMD).
        diag: Output diagnostics (layout DIAG).
    """
    mass, g, eps = vp[P_MASS], vp[P_G], gains[G_EPSILON]
    s_z, sat_z, eq_z, sw_z = sliding_axis(
        est[Z] - ref[2], est[VZ] - ref[5], ref[8], gains[G_LAMBDA_Z], gains[G_SIGMA_Z], eps
    )
    if options[O_Z_DRAG] == 1.0:
        eq_z += vp[P_KFTZ] * est[VZ] / mass  # erratum 4: the Kftz·ż/m term, as an option
    u1 = thrust_from_acceleration(
        eq_z + sw_z, est[PHI], est[THETA], mass, g, options[O_THRUST_MIN], options[O_THRUST_MAX]
    )
    sliding_xy(est, ref, gains, options, vp, u1, cmd, diag)

    psi_err = wrap_angle(est[PSI] - ref[9])
    s_p, sat_p, eq_p, sw_p = sliding_axis(
        psi_err, est[PSI_DOT] - ref[10], ref[11], gains[G_LAMBDA_PSI], gains[G_SIGMA_PSI], eps
    )
    eq_p += vp[P_KFAZ] / vp[P_IZ] * est[PSI_DOT]  # eq 16's Kfaz/Iz·ψ̇
    cmd[2] = ref[10] - gains[G_LAMBDA_PSI] * psi_err
    cmd[3] = u1
    cmd[4] = vp[P_IZ] * (eq_p + sw_p)
    diag[2], diag[3] = s_z, s_p
    diag[6], diag[7] = sat_z, sat_p
    diag[10], diag[11] = eq_z, eq_p
    diag[14], diag[15] = sw_z, sw_p
    guard_command(cmd, diag, mass * g)

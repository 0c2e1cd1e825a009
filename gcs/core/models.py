"""Vehicle models of the paper, as pure compiled kernels (SI units, radians).

Three models share the 12-value state of :mod:`gcs.core.layout` and the 5-value
command (φd, θd, yaw rate, u1, u4):

* ``autopilot`` (the paper's simulation, §II-A): translational rows of eq 11 driven by
  the identified autopilot of eq 13 for roll and pitch (input sign per erratum 2), and
  the yaw row of eq 11.
* ``identified``: the translational model fitted to Vicon data, eq 12, with the same
  autopilot; its coefficients (and a command delay) come packed from a
  :class:`gcs.core.vehicle_model.VehicleModel` in the place of ``fp``, so an identified
  vehicle (``gcs identify``) flies in the same kernel.
* ``full``: the motor-level model of eqs 1–11. An onboard attitude loop stands in for
  the AscTec autopilot: it turns (φd, θd, yaw) into torques, eq 10 is inverted to rotor
  speeds, the speeds saturate, and eq 10 forward gives the u1…u4 that act.

Each ``derivative_*`` kernel writes d(state)/dt into ``out``. Parameters arrive packed
by :meth:`gcs.core.params.VehicleParams.to_array` (indices ``P_*`` below).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from gcs.core._jit import kernel
from gcs.core.vehicle_model import (
    M_PITCH_2ZWN,
    M_PITCH_DELAY,
    M_PITCH_KWN2,
    M_PITCH_WN2,
    M_ROLL_2ZWN,
    M_ROLL_DELAY,
    M_ROLL_KWN2,
    M_ROLL_WN2,
    M_X_BIAS,
    M_X_DRAG,
    M_X_GAIN,
    M_Y_BIAS,
    M_Y_DRAG,
    M_Y_GAIN,
)

__all__ = [
    "MODEL_AUTOPILOT",
    "MODEL_FULL",
    "MODEL_IDENTIFIED",
    "MODEL_NAMES",
    "YAW_INPUT_RATE",
    "YAW_INPUT_TORQUE",
    "autopilot_attitude_accel",
    "delayed_command",
    "derivative",
    "derivative_autopilot",
    "derivative_full",
    "derivative_identified",
    "mix_forward",
    "mix_inverse",
    "rotation_matrix",
    "thrust_direction",
]

FloatArray = npt.NDArray[np.float64]

# Packed VehicleParams
P_MASS = 0
P_G = 1
P_ARM = 2
P_IX = 3
P_IY = 4
P_IZ = 5
P_KFTX = 6
P_KFTY = 7
P_KFTZ = 8
P_KFAX = 9
P_KFAY = 10
P_KFAZ = 11

# Packed FullModelParams
F_KP = 0
F_KD = 1
F_OMEGA_MIN = 2
F_OMEGA_MAX = 3
F_ATT_KP = 4
F_ATT_KD = 5
F_YAW_RATE_KP = 6

MODEL_AUTOPILOT = 0
MODEL_IDENTIFIED = 1
MODEL_FULL = 2
MODEL_NAMES = {"autopilot": MODEL_AUTOPILOT, "identified": MODEL_IDENTIFIED, "full": MODEL_FULL}

# Which command field drives the yaw row: the paper's simulation feeds the torque u4 of
# eq 16; a rate autopilot (the Hummingbird's, and ours in the full model) takes a rate.
YAW_INPUT_TORQUE = 0
YAW_INPUT_RATE = 1

# Eq 13 coefficients. The input terms carry a + sign (erratum 2): as printed (-277.32,
# -183.62) the attitude settles opposite to the command.
ROLL_DAMPING = 45.83
ROLL_STIFFNESS = 414.53
ROLL_INPUT = 277.32
PITCH_DAMPING = 42.57
PITCH_STIFFNESS = 252.15
PITCH_INPUT = 183.62

# The paper does not identify the Hummingbird's yaw-rate loop; a first-order loop at
# 20 rad/s is fast beside the position loops and slow beside the 120 Hz tick.
AUTOPILOT_YAW_RATE_KP = 20.0

# Eq 12 coefficients (Vicon fit): gain on the thrust direction, drag per unit mass, bias.
ID_GAIN_X = 10.84
ID_DRAG_X = 0.37
ID_BIAS_X = 0.16
ID_GAIN_Y = 10.49
ID_DRAG_Y = 0.18
ID_BIAS_Y = -0.28


@kernel
def rotation_matrix(phi: float, theta: float, psi: float) -> FloatArray:
    """Body-to-world rotation R = Rz(ψ)·Ry(θ)·Rx(φ), eq 3 with its (2,2) entry corrected.

    Eq 3 prints the (2,2) entry as ``SψSθSφ − CφCψ``; the product of the three
    rotations gives ``SψSθSφ + CφCψ`` (docs/paper.md, erratum 1).
    """
    cph, sph = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cps, sps = math.cos(psi), math.sin(psi)
    r = np.empty((3, 3))
    r[0, 0] = cth * cps
    r[0, 1] = cps * sth * sph - cph * sps
    r[0, 2] = cph * sth * cps + sps * sph
    r[1, 0] = cth * sps
    r[1, 1] = sps * sth * sph + cph * cps
    r[1, 2] = cph * sth * sps - cps * sph
    r[2, 0] = -sth
    r[2, 1] = cth * sph
    r[2, 2] = cth * cph
    return r


@kernel
def thrust_direction(phi: float, theta: float, psi: float) -> tuple[float, float, float]:
    """Third column of R (eq 4): the world direction of the rotors' thrust.

    The y component is ``CφSθSψ − SφCψ``; eq 11 misprints it with ``Cψ`` in the first
    product (erratum 1). At ψ = 0 a positive θ tips thrust toward +x and a positive φ
    toward −y.
    """
    cph, sph = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cps, sps = math.cos(psi), math.sin(psi)
    return (
        cph * sth * cps + sph * sps,
        cph * sth * sps - sph * cps,
        cph * cth,
    )


@kernel
def autopilot_attitude_accel(
    phi: float, phi_dot: float, phi_d: float, theta: float, theta_dot: float, theta_d: float
) -> tuple[float, float]:
    """Eq 13: the identified roll and pitch autopilot, φ̈ and θ̈ in rad/s^2.

    Steady-state gains are 277.32/414.53 = 0.669 (roll) and 183.62/252.15 = 0.728
    (pitch): a real mismatch between command and attitude that the controller's
    switching term has to absorb.
    """
    phi_ddot = -ROLL_DAMPING * phi_dot - ROLL_STIFFNESS * phi + ROLL_INPUT * phi_d
    theta_ddot = -PITCH_DAMPING * theta_dot - PITCH_STIFFNESS * theta + PITCH_INPUT * theta_d
    return phi_ddot, theta_ddot


@kernel
def _yaw_accel(
    state: FloatArray, cmd: FloatArray, vp: FloatArray, yaw_input: int, yaw_rate_kp: float
) -> float:
    """Yaw row of eq 11, ψ̈ = (u4 − Kfaz ψ̇)/Iz, with u4 from the command's torque or
    from a rate loop (u4 = Iz·k·(ψ̇d − ψ̇) + Kfaz ψ̇) when the plant takes a yaw rate."""
    psi_dot = state[11]
    if yaw_input == YAW_INPUT_TORQUE:
        u4 = cmd[4]
    else:
        u4 = vp[P_IZ] * yaw_rate_kp * (cmd[2] - psi_dot) + vp[P_KFAZ] * psi_dot
    return float((u4 - vp[P_KFAZ] * psi_dot) / vp[P_IZ])


@kernel
def _apply_ground(state: FloatArray, out: FloatArray) -> None:
    """Ground contact at z = 0: the ground carries the vehicle while the net vertical
    force points down, and static friction holds it in place."""
    if state[2] <= 0.0 and out[5] <= 0.0 and state[5] <= 0.0:
        out[0] = 0.0
        out[1] = 0.0
        out[2] = 0.0
        out[3] = 0.0
        out[4] = 0.0
        out[5] = 0.0


@kernel
def _kinematic_rows(state: FloatArray, out: FloatArray) -> None:
    """d(position)/dt = velocity and d(angles)/dt = angle rates, shared by every model."""
    out[0] = state[3]
    out[1] = state[4]
    out[2] = state[5]
    out[6] = state[9]
    out[7] = state[10]
    out[8] = state[11]


@kernel
def _translation_eq11(
    state: FloatArray, u1: float, vp: FloatArray, wind: FloatArray, out: FloatArray
) -> tuple[float, float, float]:
    """The translational rows of eq 11 with a constant world-frame force Fw (N):
    ẍ = ((CφSθCψ + SφSψ)·u1 − Kftx·ẋ + Fwx)/m, likewise y, and z with −g.

    Returns the thrust direction, so that a caller need not compute it again."""
    m = vp[P_MASS]
    dx, dy, dz = thrust_direction(state[6], state[7], state[8])
    out[3] = (dx * u1 - vp[P_KFTX] * state[3] + wind[0]) / m
    out[4] = (dy * u1 - vp[P_KFTY] * state[4] + wind[1]) / m
    out[5] = (dz * u1 - vp[P_KFTZ] * state[5] + wind[2]) / m - vp[P_G]
    return dx, dy, dz


@kernel
def _autopilot_rows(state: FloatArray, cmd: FloatArray, vp: FloatArray, yaw_input: int,
                    out: FloatArray) -> None:  # fmt: skip
    """Roll and pitch by the eq 13 autopilot, yaw by eq 11's row (or a rate loop)."""
    out[9], out[10] = autopilot_attitude_accel(
        state[6], state[9], cmd[0], state[7], state[10], cmd[1]
    )
    out[11] = _yaw_accel(state, cmd, vp, yaw_input, AUTOPILOT_YAW_RATE_KP)


@kernel
def derivative_autopilot(
    state: FloatArray,
    cmd: FloatArray,
    vp: FloatArray,
    wind: FloatArray,
    yaw_input: int,
    ground: bool,
    out: FloatArray,
) -> None:
    """The paper's simulation model: eq 11 (translation) + eq 13 (attitude) + yaw row.

    ẍ = ((CφSθCψ + SφSψ)·u1 − Kftx·ẋ + Fwx)/m, and likewise y, z (with −g on z);
    ``wind`` is a constant world-frame force Fw in N.
    """
    _kinematic_rows(state, out)
    _translation_eq11(state, cmd[3], vp, wind, out)
    _autopilot_rows(state, cmd, vp, yaw_input, out)
    if ground:
        _apply_ground(state, out)


@kernel
def derivative_identified(
    state: FloatArray,
    cmd: FloatArray,
    vp: FloatArray,
    mp: FloatArray,
    wind: FloatArray,
    yaw_input: int,
    ground: bool,
    out: FloatArray,
) -> None:
    """Eq 12's translational model with eq 13's autopilot, coefficients from ``mp``.

    ``mp`` is :meth:`gcs.core.vehicle_model.VehicleModel.to_array` (default: the paper's
    eq 12 and eq 13). ẍ = G·k·(CφSθCψ + SφSψ) − D·ẋ + B and
    ÿ = G·k·(CφSθSψ − SφCψ) − D·ẏ + B, where k = u1/(m g) so the fit (made at hover
    thrust) scales with thrust; φ̈ = −2ζωn φ̇ − ωn² φ + Kωn² φd (θ alike). The ÿ row takes
    the corrected trigonometry of erratum 1 and a + sign: the printed − is the mirrored
    frame of erratum 2. The fit has no z row, so z follows eq 11. The command delay of
    ``mp`` is applied by the caller (it needs past commands).
    """
    m = vp[P_MASS]
    k = cmd[3] / (m * vp[P_G])
    _kinematic_rows(state, out)
    dx, dy, _ = _translation_eq11(state, cmd[3], vp, wind, out)  # z stays eq 11's
    out[3] = mp[M_X_GAIN] * k * dx - mp[M_X_DRAG] * state[3] + mp[M_X_BIAS] + wind[0] / m
    out[4] = mp[M_Y_GAIN] * k * dy - mp[M_Y_DRAG] * state[4] + mp[M_Y_BIAS] + wind[1] / m
    out[9] = -mp[M_ROLL_2ZWN] * state[9] - mp[M_ROLL_WN2] * state[6] + mp[M_ROLL_KWN2] * cmd[0]
    out[10] = -mp[M_PITCH_2ZWN] * state[10] - mp[M_PITCH_WN2] * state[7] + mp[M_PITCH_KWN2] * cmd[1]
    out[11] = _yaw_accel(state, cmd, vp, yaw_input, AUTOPILOT_YAW_RATE_KP)
    if ground:
        _apply_ground(state, out)


@kernel
def delayed_command(model: int, mp: FloatArray, cmd: FloatArray, k: int, out: FloatArray) -> None:
    """The command that acts at tick ``k``: row k of ``cmd``, with φd and θd taken
    ``delay_ticks`` rows earlier for the identified model (level before the first row)."""
    for j in range(out.shape[0]):
        out[j] = cmd[k, j]
    if model == MODEL_IDENTIFIED:
        dr = int(mp[M_ROLL_DELAY])
        dp = int(mp[M_PITCH_DELAY])
        out[0] = cmd[k - dr, 0] if k - dr >= 0 else 0.0
        out[1] = cmd[k - dp, 1] if k - dp >= 0 else 0.0


@kernel
def mix_inverse(
    u1: float, u2: float, u3: float, u4: float, Kp: float, Kd: float
) -> tuple[float, float, float, float]:
    """Eq 10 solved for the squared rotor speeds ω1²…ω4² (rad²/s²), unclipped."""
    a = u1 / Kp
    b = u2 / Kp
    c = u3 / Kp
    d = u4 / Kd
    s13 = 0.5 * (a + d)
    s24 = 0.5 * (a - d)
    return 0.5 * (s13 - b), 0.5 * (s24 - c), 0.5 * (s13 + b), 0.5 * (s24 + c)


@kernel
def mix_forward(
    w1: float, w2: float, w3: float, w4: float, Kp: float, Kd: float
) -> tuple[float, float, float, float]:
    """Eq 10: squared rotor speeds → (u1, u2, u3, u4), N and N·m/d-less torques.

    u1 is the total thrust Σ Kp ω² (eq 5); u2, u3 are thrust differences that the arm
    length d turns into roll and pitch torques (eq 8); u4 is the yaw counter-torque.
    """
    u1 = Kp * (w1 + w2 + w3 + w4)
    u2 = Kp * (w3 - w1)
    u3 = Kp * (w4 - w2)
    u4 = Kd * (w1 - w2 + w3 - w4)
    return u1, u2, u3, u4


@kernel
def derivative_full(
    state: FloatArray,
    cmd: FloatArray,
    vp: FloatArray,
    fp: FloatArray,
    wind: FloatArray,
    yaw_input: int,
    ground: bool,
    out: FloatArray,
) -> None:
    """The motor-level model, eqs 1–11, under an onboard attitude loop.

    The loop asks for φ̈ = kp(φd − φ) − kd φ̇ (and θ̈ alike) and the yaw torque of the
    command (or a rate loop), converts them to u2, u3, u4 through the rotational rows of
    eq 11, inverts eq 10, clips each rotor to [ω_min, ω_max], and applies eq 10 forward:
    the vehicle feels the saturated u1…u4, not the requested ones. The θ row uses Kfay
    (eq 11 prints Kfax, erratum 1).
    """
    d = vp[P_ARM]
    Kp = fp[F_KP]
    Kd = fp[F_KD]
    phi, theta = state[6], state[7]
    phi_dot, theta_dot, psi_dot = state[9], state[10], state[11]

    phi_ddot_req = fp[F_ATT_KP] * (cmd[0] - phi) - fp[F_ATT_KD] * phi_dot
    theta_ddot_req = fp[F_ATT_KP] * (cmd[1] - theta) - fp[F_ATT_KD] * theta_dot
    u2_req = (vp[P_IX] * phi_ddot_req + vp[P_KFAX] * phi_dot) / d
    u3_req = (vp[P_IY] * theta_ddot_req + vp[P_KFAY] * theta_dot) / d
    if yaw_input == YAW_INPUT_TORQUE:
        u4_req = cmd[4]
    else:
        u4_req = vp[P_IZ] * fp[F_YAW_RATE_KP] * (cmd[2] - psi_dot) + vp[P_KFAZ] * psi_dot

    w1, w2, w3, w4 = mix_inverse(cmd[3], u2_req, u3_req, u4_req, Kp, Kd)
    lo = fp[F_OMEGA_MIN] * fp[F_OMEGA_MIN]
    hi = fp[F_OMEGA_MAX] * fp[F_OMEGA_MAX]
    w1 = min(max(w1, lo), hi)
    w2 = min(max(w2, lo), hi)
    w3 = min(max(w3, lo), hi)
    w4 = min(max(w4, lo), hi)
    u1, u2, u3, u4 = mix_forward(w1, w2, w3, w4, Kp, Kd)

    _kinematic_rows(state, out)
    _translation_eq11(state, u1, vp, wind, out)
    out[9] = (d * u2 - vp[P_KFAX] * phi_dot) / vp[P_IX]
    out[10] = (d * u3 - vp[P_KFAY] * theta_dot) / vp[P_IY]
    out[11] = (u4 - vp[P_KFAZ] * psi_dot) / vp[P_IZ]
    if ground:
        _apply_ground(state, out)


@kernel
def derivative(
    model: int,
    state: FloatArray,
    cmd: FloatArray,
    vp: FloatArray,
    fp: FloatArray,
    wind: FloatArray,
    yaw_input: int,
    ground: bool,
    out: FloatArray,
) -> None:
    """Dispatches to the model named by ``model`` (``MODEL_*``); ``fp`` is the full
    model's rotor constants, or the identified model's coefficients."""
    if model == MODEL_AUTOPILOT:
        derivative_autopilot(state, cmd, vp, wind, yaw_input, ground, out)
    elif model == MODEL_IDENTIFIED:
        derivative_identified(state, cmd, vp, fp, wind, yaw_input, ground, out)
    else:
        derivative_full(state, cmd, vp, fp, wind, yaw_input, ground, out)

"""Frames, quaternions and thrust at the MAVLink boundary (pure math, no I/O).

Inside the project the world is x, y, z with z up (ENU) and the body is x forward, y left,
z up (FLU); angles are ZYX Euler angles φ, θ, ψ with R = Rz(ψ)·Ry(θ)·Rx(φ). MAVLink's
world is NED and its body FRD. The two are related by fixed rotations,

    R_ned_frd = T · R_enu_flu · D,   T = [[0,1,0],[1,0,0],[0,0,-1]],   D = diag(1,-1,-1),

which in Euler angles is: roll = φ, pitch = −θ, yaw = π/2 − ψ. Positions and velocities
map as (north, east, down) = (y, x, −z). Everything that crosses the link goes through
this module, so every sign is pinned by a test once.

Quaternions are (w, x, y, z), body to world, as in MAVLink.
"""

from __future__ import annotations

import dataclasses
import math

from gcs.core._validate import check_range

__all__ = [
    "AttitudeSigns",
    "ThrustMap",
    "body_rates_flu",
    "enu_to_ned",
    "euler_enu_to_ned",
    "euler_ned_to_enu",
    "euler_rates_from_body",
    "euler_to_quat",
    "finite_or",
    "ned_to_enu",
    "quat_to_euler",
    "wrap",
]

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


def wrap(a: float) -> float:
    """Wraps an angle to [−π, π), rad."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def finite_or(value: float, fallback: float) -> float:
    """``value`` when finite, else ``fallback`` (the last line of the no-NaN guarantee)."""
    return value if math.isfinite(value) else fallback


def enu_to_ned(x: float, y: float, z: float) -> Vec3:
    """A world vector (position or velocity) from ENU z-up to NED."""
    return (y, x, -z)


def ned_to_enu(n: float, e: float, d: float) -> Vec3:
    """A world vector from NED to ENU z-up (the map is its own inverse)."""
    return (e, n, -d)


def euler_enu_to_ned(phi: float, theta: float, psi: float) -> Vec3:
    """ZYX Euler angles of the body in ENU/FLU to roll, pitch, yaw in NED/FRD, rad."""
    return (phi, -theta, wrap(0.5 * math.pi - psi))


def euler_ned_to_enu(roll: float, pitch: float, yaw: float) -> Vec3:
    """Roll, pitch, yaw in NED/FRD to ZYX Euler angles φ, θ, ψ in ENU/FLU, rad."""
    return (roll, -pitch, wrap(0.5 * math.pi - yaw))


def euler_to_quat(roll: float, pitch: float, yaw: float) -> Quat:
    """ZYX Euler angles to a unit quaternion (w, x, y, z): q = qz(yaw)·qy(pitch)·qx(roll)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def quat_to_euler(w: float, x: float, y: float, z: float) -> Vec3:
    """A quaternion (w, x, y, z; normalised here) to ZYX Euler angles (roll, pitch, yaw)."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 1e-9 or not math.isfinite(n):
        return (0.0, 0.0, 0.0)
    w, x, y, z = w / n, x / n, y / n, z / n
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (roll, pitch, yaw)


def body_rates_flu(
    phi: float, theta: float, phi_dot: float, theta_dot: float, psi_dot: float
) -> Vec3:
    """Body rates p, q, r (FLU, rad/s) from ZYX Euler-angle rates."""
    sph, cph = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    p = phi_dot - sth * psi_dot
    q = cph * theta_dot + sph * cth * psi_dot
    r = -sph * theta_dot + cph * cth * psi_dot
    return (p, q, r)


def euler_rates_from_body(phi: float, theta: float, p: float, q: float, r: float) -> Vec3:
    """ZYX Euler-angle rates from body rates (FLU); singular at θ = ±90°, clamped there."""
    sph, cph = math.sin(phi), math.cos(phi)
    cth = max(math.cos(theta), 1e-6)
    tth = math.sin(theta) / cth
    phi_dot = p + (sph * q + cph * r) * tth
    theta_dot = cph * q - sph * r
    psi_dot = (sph * q + cph * r) / cth
    return (phi_dot, theta_dot, psi_dot)


@dataclasses.dataclass(frozen=True, kw_only=True)
class AttitudeSigns:
    """Per-vehicle signs of the roll and pitch commands (docs/paper.md, erratum 2).

    The controller works in the physical frame (a positive φd rolls toward −y). An
    autopilot whose command frame is mirrored gets the sign flipped here, at its boundary,
    never in the controller.

    Attributes:
        roll: +1 (normal) or −1 (mirrored roll command).
        pitch: +1 (normal) or −1 (mirrored pitch command).
    """

    roll: int = 1
    pitch: int = 1

    def __post_init__(self) -> None:
        for name in ("roll", "pitch"):
            if getattr(self, name) not in (1, -1):
                raise ValueError(
                    f"attitude sign {name} must be 1 or -1, got {getattr(self, name)!r}"
                )

    @classmethod
    def named(cls, name: str) -> AttitudeSigns:
        """``normal`` or ``mirrored`` (both roll and pitch flipped, as the paper's autopilot)."""
        if name == "normal":
            return cls()
        if name == "mirrored":
            return cls(roll=-1, pitch=-1)
        raise ValueError(f"attitude sign must be normal or mirrored, got {name!r}")


@dataclasses.dataclass(frozen=True, kw_only=True)
class ThrustMap:
    """Newtons to the autopilot's normalised thrust, 0…1, through a per-vehicle calibration.

    The model is u1 / (m·g) = (throttle / hover_throttle) ** exponent: exponent 1 is the
    linear map most autopilots apply after their own thrust linearisation, 2 is the raw
    rotor law (thrust ∝ speed², speed ∝ throttle).

    Attributes:
        weight: m·g, N (the thrust that holds a hover).
        hover_throttle: The normalised thrust that holds m·g, (0, 1).
        exponent: Curve exponent, [0.5, 3].
        throttle_min: Lowest throttle sent while flying, [0, 1].
        throttle_max: Highest throttle sent, [0, 1].
    """

    weight: float = 0.5 * 9.8
    hover_throttle: float = 0.5
    exponent: float = 1.0
    throttle_min: float = 0.0
    throttle_max: float = 1.0

    def __post_init__(self) -> None:
        check_range("thrust", "weight", self.weight, lo=0.0, hi=1000.0, lo_open=True, unit="N")
        check_range("thrust", "hover_throttle", self.hover_throttle, lo=0.05, hi=0.95, unit="")
        check_range("thrust", "exponent", self.exponent, lo=0.5, hi=3.0, unit="")
        check_range("thrust", "throttle_min", self.throttle_min, lo=0.0, hi=1.0, unit="")
        check_range("thrust", "throttle_max", self.throttle_max, lo=0.0, hi=1.0, unit="")
        if self.throttle_min >= self.throttle_max:
            raise ValueError(
                f"thrust throttle_min {self.throttle_min:g} must be below "
                f"throttle_max {self.throttle_max:g}"
            )

    def to_throttle(self, thrust: float) -> float:
        """Thrust u1 (N) to normalised throttle, clamped; a non-finite thrust gives hover."""
        if not math.isfinite(thrust):
            thrust = self.weight
        ratio = max(thrust, 0.0) / self.weight
        throttle = self.hover_throttle * float(ratio ** (1.0 / self.exponent))
        return float(min(max(throttle, self.throttle_min), self.throttle_max))

    def to_newtons(self, throttle: float) -> float:
        """Normalised throttle to thrust u1, N (the inverse, for emulators and logs)."""
        if not math.isfinite(throttle):
            return 0.0
        throttle = min(max(throttle, 0.0), 1.0)
        return self.weight * float((throttle / self.hover_throttle) ** self.exponent)


def attitude_target(
    phi_d: float,
    theta_d: float,
    yaw_sp: float,
    thrust: float,
    *,
    thrust_map: ThrustMap,
    signs: AttitudeSigns,
    tilt_max: float,
) -> tuple[Quat, float, bool]:
    """What one SET_ATTITUDE_TARGET carries, from the controller's command.

    Args:
        phi_d: Desired roll φd (ENU/FLU, physical frame), rad.
        theta_d: Desired pitch θd, rad.
        yaw_sp: Yaw setpoint ψ (ENU), rad.
        thrust: u1, N.
        thrust_map: The vehicle's thrust calibration.
        signs: The autopilot's roll and pitch command signs.
        tilt_max: Largest |φd| and |θd| sent, rad.

    Returns:
        The NED/FRD quaternion (w, x, y, z), the normalised thrust, and whether anything had
        to be replaced or clamped (a non-finite input, or a tilt beyond ``tilt_max``).
    """
    fixed = False
    values = []
    for v in (phi_d, theta_d, yaw_sp):
        if not math.isfinite(v):
            fixed = True
            v = 0.0
        values.append(v)
    phi, theta, psi = values
    if abs(phi) > tilt_max or abs(theta) > tilt_max:
        fixed = True
        phi = min(max(phi, -tilt_max), tilt_max)
        theta = min(max(theta, -tilt_max), tilt_max)
    if not math.isfinite(thrust):
        fixed = True
    roll, pitch, yaw = euler_enu_to_ned(signs.roll * phi, signs.pitch * theta, psi)
    q = euler_to_quat(roll, pitch, yaw)
    return q, thrust_map.to_throttle(thrust), fixed

"""Frames and rotations: ENU/FLU (the project's) and NED/FRD (MAVLink's), pure math.

Inside the project the world is x, y, z with z up (ENU) and the body is x forward, y left,
z up (FLU); angles are ZYX Euler angles φ, θ, ψ with R = Rz(ψ)·Ry(θ)·Rx(φ). MAVLink's
world is NED and its body FRD. The two are related by fixed rotations,

    R_ned_frd = T · R_enu_flu · D,   T = [[0,1,0],[1,0,0],[0,0,-1]],   D = diag(1,-1,-1),

which in Euler angles is: roll = φ, pitch = −θ, yaw = π/2 − ψ. Positions and velocities
map as (north, east, down) = (y, x, −z). Every adapter that crosses into NED (the MAVLink
link, the emulator, mocap bridges, logs) converts here, so every sign is pinned by a test
once.

Quaternions are (w, x, y, z), body to world, as in MAVLink and ROS.
"""

from __future__ import annotations

import math

from gcs.core.angles import wrap_angle

__all__ = [
    "Quat",
    "Vec3",
    "body_rates_flu",
    "enu_to_ned",
    "euler_enu_to_ned",
    "euler_ned_to_enu",
    "euler_rates_from_body",
    "euler_to_quat",
    "ned_to_enu",
    "quat_to_euler",
    "wrap_angle",
]

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


def enu_to_ned(x: float, y: float, z: float) -> Vec3:
    """A world vector (position or velocity) from ENU z-up to NED."""
    return (y, x, -z)


def ned_to_enu(n: float, e: float, d: float) -> Vec3:
    """A world vector from NED to ENU z-up (the map is its own inverse)."""
    return (e, n, -d)


def euler_enu_to_ned(phi: float, theta: float, psi: float) -> Vec3:
    """ZYX Euler angles of the body in ENU/FLU to roll, pitch, yaw in NED/FRD, rad."""
    return (phi, -theta, wrap_angle(0.5 * math.pi - psi))


def euler_ned_to_enu(roll: float, pitch: float, yaw: float) -> Vec3:
    """Roll, pitch, yaw in NED/FRD to ZYX Euler angles φ, θ, ψ in ENU/FLU, rad."""
    return (roll, -pitch, wrap_angle(0.5 * math.pi - yaw))


def euler_to_quat(roll: float, pitch: float, yaw: float) -> Quat:
    """ZYX Euler angles (rad) to a unit quaternion (w, x, y, z): q = qz(yaw)·qy(pitch)·qx(roll)."""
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
    """A quaternion (w, x, y, z; normalised here) to ZYX Euler angles (roll, pitch, yaw), rad.

    A zero or non-finite quaternion gives level, (0, 0, 0): callers gate poses, not this.
    """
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
    """Body rates p, q, r (FLU, rad/s) from ZYX Euler-angle rates (rad/s)."""
    sph, cph = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    p = phi_dot - sth * psi_dot
    q = cph * theta_dot + sph * cth * psi_dot
    r = -sph * theta_dot + cph * cth * psi_dot
    return (p, q, r)


def euler_rates_from_body(phi: float, theta: float, p: float, q: float, r: float) -> Vec3:
    """ZYX Euler-angle rates (rad/s) from body rates (FLU); singular at θ = ±90°, clamped there."""
    sph, cph = math.sin(phi), math.cos(phi)
    cth = max(math.cos(theta), 1e-6)
    tth = math.sin(theta) / cth
    phi_dot = p + (sph * q + cph * r) * tth
    theta_dot = cph * q - sph * r
    psi_dot = (sph * q + cph * r) / cth
    return (phi_dot, theta_dot, psi_dot)

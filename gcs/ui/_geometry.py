"""Small pure helpers of the 3D view: attitude quaternions and error colours."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

__all__ = ["error_colors", "quat_from_euler", "ray_at_height"]

FloatArray = npt.NDArray[np.float64]


def quat_from_euler(phi: float, theta: float, psi: float) -> tuple[float, float, float, float]:
    """The (w, x, y, z) quaternion of R = Rz(ψ)·Ry(θ)·Rx(φ) (the paper's eq 3), angles in rad."""
    cr, sr = math.cos(phi / 2.0), math.sin(phi / 2.0)
    cp, sp = math.cos(theta / 2.0), math.sin(theta / 2.0)
    cy, sy = math.cos(psi / 2.0), math.sin(psi / 2.0)
    return (
        cy * cp * cr + sy * sp * sr,
        cy * cp * sr - sy * sp * cr,
        cy * sp * cr + sy * cp * sr,
        sy * cp * cr - cy * sp * sr,
    )


def error_colors(error_mm: FloatArray, *, full_scale_mm: float = 50.0) -> npt.NDArray[np.uint8]:
    """RGB per sample for a tracking error in mm: green at 0, yellow at half scale, red at
    full scale and beyond."""
    u = np.clip(np.asarray(error_mm, dtype=np.float64) / full_scale_mm, 0.0, 1.0)
    red = np.clip(2.0 * u, 0.0, 1.0)
    green = np.clip(2.0 * (1.0 - u), 0.0, 1.0)
    rgb = np.stack([red * 230 + 20, green * 200 + 30, np.full_like(u, 40.0)], axis=-1)
    return rgb.astype(np.uint8)


def ray_at_height(
    origin: tuple[float, float, float], direction: tuple[float, float, float], z: float
) -> tuple[float, float, float] | None:
    """Where a ray from ``origin`` along ``direction`` meets the plane at height ``z`` (m),
    or None if it runs parallel to the plane or away from it."""
    dz = direction[2]
    if abs(dz) < 1e-9:
        return None
    s = (z - origin[2]) / dz
    if s <= 0.0:
        return None
    return (origin[0] + s * direction[0], origin[1] + s * direction[1], float(z))

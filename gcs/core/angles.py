"""Angle wrapping, one definition for the kernels and one for arrays."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from gcs.core._jit import kernel

__all__ = ["wrap_angle", "wrap_angles"]


@kernel
def wrap_angle(a: float) -> float:
    """Wraps an angle to [−π, π), rad."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def wrap_angles(a: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """:func:`wrap_angle` over an array."""
    return np.asarray((np.asarray(a, dtype=np.float64) + math.pi) % (2.0 * math.pi) - math.pi)

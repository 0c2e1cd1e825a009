"""Smooth legs between two reference states: take-off, approach, stop, landing.

A leg is a quintic per axis (x, y, z, yaw) that meets position, velocity and acceleration
at both ends, so handing over from whatever the vehicle was doing to a trajectory's start
(or from a trajectory to rest) never commands a jump in any of them.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from gcs.core import layout

from ._base import TrajectoryBase, as_times

__all__ = ["Transition", "quintic_coefficients"]

FloatArray = npt.NDArray[np.float64]


def quintic_coefficients(
    p0: FloatArray,
    v0: FloatArray,
    a0: FloatArray,
    p1: FloatArray,
    v1: FloatArray,
    a1: FloatArray,
    duration: float,
) -> FloatArray:
    """Coefficients c[k, axis] of p(τ) = Σ c_k τ^k, τ ∈ [0, T], meeting both end states."""
    T = duration
    c = np.zeros((6, p0.size))
    c[0], c[1], c[2] = p0, v0, 0.5 * a0
    # Remaining three coefficients from p, v, a at τ = T (closed form of the 3×3 solve).
    dp = p1 - (p0 + v0 * T + 0.5 * a0 * T * T)
    dv = v1 - (v0 + a0 * T)
    da = a1 - a0
    c[3] = (10.0 * dp - 4.0 * dv * T + 0.5 * da * T * T) / T**3
    c[4] = (-15.0 * dp + 7.0 * dv * T - da * T * T) / T**4
    c[5] = (6.0 * dp - 3.0 * dv * T + 0.5 * da * T * T) / T**5
    return c


class Transition(TrajectoryBase):
    """A leg from one reference row to another in ``duration`` seconds.

    Args:
        start: Reference row (layout REF) at the leg's start.
        end: Reference row at its end; yaw is reached the short way round.
        duration: Length, s, in (0, 3600].
    """

    name = "transition"

    def __init__(self, start: FloatArray, end: FloatArray, duration: float) -> None:
        if not math.isfinite(duration) or not 0.0 < duration <= 3600.0:
            raise ValueError(f"transition duration must be in (0, 3600] s, got {duration!r}")
        s = np.asarray(start, dtype=np.float64)
        e = np.asarray(end, dtype=np.float64).copy()
        if s.shape != (layout.REF_SIZE,) or e.shape != (layout.REF_SIZE,):
            raise ValueError(f"transition ends must be reference rows of {layout.REF_SIZE}")
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(e))):
            raise ValueError("transition ends must be finite")
        e[layout.REF_PSI] = s[layout.REF_PSI] + (
            (e[layout.REF_PSI] - s[layout.REF_PSI] + math.pi) % (2.0 * math.pi) - math.pi
        )
        idx_p = [0, 1, 2, layout.REF_PSI]
        idx_v = [3, 4, 5, layout.REF_PSI_DOT]
        idx_a = [6, 7, 8, layout.REF_PSI_DDOT]
        self._coef = quintic_coefficients(
            s[idx_p], s[idx_v], s[idx_a], e[idx_p], e[idx_v], e[idx_a], duration
        )
        self._duration = float(duration)
        self._start = s
        self._end = e

    @property
    def duration(self) -> float:
        """Length of the leg, s."""
        return self._duration

    @property
    def end(self) -> FloatArray:
        """The reference row the leg ends on."""
        return self._end.copy()

    def sample(self, t: npt.ArrayLike) -> FloatArray:
        """Reference rows at times ``t`` (s, from the leg's start); held at the ends."""
        tau = np.clip(as_times(t), 0.0, self._duration)[:, None]
        c = self._coef
        pos = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))))
        vel = c[1] + tau * (2 * c[2] + tau * (3 * c[3] + tau * (4 * c[4] + tau * 5 * c[5])))
        acc = 2 * c[2] + tau * (6 * c[3] + tau * (12 * c[4] + tau * 20 * c[5]))
        out = np.empty((tau.shape[0], layout.REF_SIZE))
        out[:, 0:3] = pos[:, 0:3]
        out[:, 3:6] = vel[:, 0:3]
        out[:, 6:9] = acc[:, 0:3]
        out[:, layout.REF_PSI] = pos[:, 3]
        out[:, layout.REF_PSI_DOT] = vel[:, 3]
        out[:, layout.REF_PSI_DDOT] = acc[:, 3]
        return out

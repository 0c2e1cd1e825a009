"""``stsmc``: the super-twisting algorithm, a continuous second-order sliding mode.

On the sliding variable of eq 14, s = q̃̇ + λq̃, the switching part of the demand is

    w = −k₁·|s|^½·sign(s) + v,    v̇ = −k₂·sign(s),

so on the model ṡ = w + d. The discontinuity sits under an integral, so w is continuous
and needs no boundary layer; v converges to −d and cancels a constant (or Lipschitz)
disturbance exactly. Moreno and Osorio's quadratic Lyapunov function V = ζᵀPζ with
ζ = (|s|^½·sign(s), v + d) gives V̇ ≤ −c·V^½ (c > 0), so s and ṡ reach zero in a finite
time T ≤ 2·V(0)^½/c. For a constant d (|ḋ| ≤ L = 0) that holds for any k₁, k₂ > 0; for
L > 0 Levant's sufficient condition is k₂ > L, k₁² ≥ 4L(k₂ + L)/(k₂ − L). The defaults
(k₁ = 1.0, k₂ = 0.3 m/s³ for x, y and ψ) were tuned on the autopilot plant: the attitude
loop's lag (eq 13) is unmodelled dynamics for this law, and a larger k₂ (1.1, the usual
rule of thumb k₂ = 1.1·L for L = 1) turns it into a slow limit cycle (8 mm at hover in
wind against 0.8 mm), while a larger k₁ passes more mocap noise into the command.

In discrete time (a 120 Hz tick) s converges to a band of width O(T²) and v wobbles by
k₂·T per tick, so the commanded angle's chatter shrinks with the tick instead of
growing as with sign(s).

Anti-windup: |v| ≤ ``V_MAX``, beyond which the tilt limit is reached anyway.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
import numpy.typing as npt

from gcs.core._jit import kernel

__all__ = ["V_MAX", "twisting_axis"]

FloatArray = npt.NDArray[np.float64]

V_MAX: Final = 10.0  # bound on v, m/s^2 (rad/s^2 for yaw): g·tan 30° is 5.7 m/s^2


@kernel
def twisting_axis(
    err: float,
    err_dot: float,
    acc_d: float,
    lam: float,
    k1: float,
    k2: float,
    state: FloatArray,
    slot: int,
    dt: float,
) -> tuple[float, float, float, float]:
    """One axis of ``stsmc``; updates v in ``state[slot]`` (explicit Euler over the tick).

    Returns:
        (s, |s|^½·sign(s), equivalent part q̈_d − λq̃̇, switching part w).
    """
    s = err_dot + lam * err
    sgn = 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)
    root = math.sqrt(abs(s)) * sgn
    w = -k1 * root + state[slot]
    if math.isfinite(s):
        state[slot] = min(max(state[slot] - k2 * sgn * dt, -V_MAX), V_MAX)
    return s, root, acc_d - lam * err_dot, w

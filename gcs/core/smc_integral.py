"""``smc-i``: the sliding surface of eq 14 with an integral, s = q̃̇ + λq̃ + λᵢ∫q̃.

Why: inside the boundary layer |s| < ε the classic law is a proportional law on s, so a
constant disturbance d (a wind force, the autopilot's 0.67 gain) is only balanced by a
constant s, that is by a constant error q̃ = s/λ: 144 mm at hover in a 0.2 N wind. With the
integral in s, the balancing s is carried by λᵢ∫q̃ and the error itself goes to zero.

The acceleration demand is q̈_d − λq̃̇ − λᵢq̃ − σ·sat(s), which makes ṡ = −σ·sat(s) (+ d)
on the model, exactly as for eq 14. On s = s* (constant), q̃ obeys
q̃̈ + λq̃̇ + λᵢq̃ = 0: ωn = √λᵢ, ζ = λ/(2√λᵢ). The default λᵢ = λ²/2 gives ζ = 1/√2
(λ = 2, λᵢ = 2: ωn = 1.4 rad/s); λ²/4 would be critically damped but twice as slow to
remove the offset.

Anti-windup: ∫q̃ integrates only inside the boundary layer (|s| < ε) and is held to
|λᵢ∫q̃| ≤ ε, the layer's own width. Outside the layer the classic reaching law acts
alone, so a large transient (take-off, a step) cannot wind the integral up. A constant
disturbance up to σ/2 is therefore removed in full (σ·sat(ε) = σ/2).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from gcs.core._jit import kernel

__all__ = ["integral_axis"]

FloatArray = npt.NDArray[np.float64]


@kernel
def integral_axis(
    err: float,
    err_dot: float,
    acc_d: float,
    lam: float,
    lam_i: float,
    sigma: float,
    epsilon: float,
    state: FloatArray,
    slot: int,
    dt: float,
) -> tuple[float, float, float, float]:
    """One axis of ``smc-i``; updates ``state[slot]`` (∫q̃, in the axis' unit · s).

    Returns:
        (s, sat(s), equivalent part q̈_d − λq̃̇ − λᵢq̃, switching part −σ·sat(s)).
    """
    s = err_dot + lam * err + lam_i * state[slot]
    sw = s / (abs(s) + epsilon)
    if abs(s) < epsilon and lam * abs(err) < 0.5 * epsilon and lam_i > 0.0:
        bound = epsilon / lam_i
        state[slot] = min(max(state[slot] + err * dt, -bound), bound)
    return s, sw, acc_d - lam * err_dot - lam_i * err, -sigma * sw

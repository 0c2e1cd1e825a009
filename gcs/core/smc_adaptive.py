"""``smc-adaptive``: the classic law of eqs 14–18 with σ adapted online.

The switching gain has to exceed the model error (§III), which is unknown; a fixed σ is
either too small for a gust or larger (and chattier) than it needs to be the rest of
the time. Here each axis carries σ̂, with

    σ̂̇ = γ·|s|·[|s| > ε] − ρ·(σ̂ − σ),    σmin ≤ σ̂ ≤ σmax,

starting at the axis' σ. Outside the boundary layer σ̂ grows while the system is away
from its surface; the leakage ρ pulls it back toward the configured σ, so noise (which
keeps |s| inside the layer) cannot ratchet it up, and the projection onto
[σmin, σmax] bounds it whatever the input.

Lyapunov: with V = ½s² + (σ̂ − σ*)²/(2γ) and σ* ≥ |d| + η, outside the layer
V̇ ≤ −η|s| − (ρ/γ)(σ̂ − σ)(σ̂ − σ*), which is negative for |s| large enough: s enters the
layer, and σ̂ stays bounded (by the projection, and by leakage inside the layer).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from gcs.core._jit import kernel

__all__ = ["adaptive_axis"]

FloatArray = npt.NDArray[np.float64]


@kernel
def adaptive_axis(
    err: float,
    err_dot: float,
    acc_d: float,
    lam: float,
    sigma: float,
    epsilon: float,
    gamma: float,
    rho: float,
    sigma_min: float,
    sigma_max: float,
    state: FloatArray,
    slot: int,
    dt: float,
) -> tuple[float, float, float, float]:
    """One axis of ``smc-adaptive``; updates σ̂ in ``state[slot]``.

    Returns:
        (s, sat(s), equivalent part q̈_d − λq̃̇, switching part −σ̂·sat(s)).
    """
    s = err_dot + lam * err
    sw = s / (abs(s) + epsilon)
    sig = state[slot]
    out = -sig * sw
    grow = gamma * abs(s) if abs(s) > epsilon else 0.0
    nxt = sig + (grow - rho * (sig - sigma)) * dt
    if nxt == nxt:  # not NaN: a non-finite estimate must not poison σ̂
        state[slot] = min(max(nxt, sigma_min), sigma_max)
    return s, sw, acc_d - lam * err_dot, out

"""Column layout of the state a built-in control law carries from tick to tick.

The compiled loop hands every law one flat float64 array (``KernelController``'s
``integral``); these constants name its columns. All zeros is the state of a law that has
just been reset: the first tick after it fills in what needs a start value (σ̂ = σ).
"""

from __future__ import annotations

from typing import Final

__all__ = [
    "LAW_STATE_SIZE",
    "S_INTEGRAL",
    "S_PID",
    "S_PREV_ANGLES",
    "S_READY",
    "S_SIGMA",
    "S_V",
]

S_PID: Final = 0  # 4: the PID integrators ∫q̃ of x, y, z, ψ (``pid``, ``*-pid``)
S_INTEGRAL: Final = 4  # 4: smc-i's ∫q̃ per axis
S_V: Final = 8  # 4: stsmc's integral term v per axis
S_SIGMA: Final = 12  # 4: smc-adaptive's σ̂ per axis
S_PREV_ANGLES: Final = 16  # 2: the lead's low-passed φd, θd (autopilot compensation)
S_READY: Final = 18  # 0.0 until the first tick after a reset has run
LAW_STATE_SIZE: Final = 19
